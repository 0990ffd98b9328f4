"""tgmp_train.runners: training loops and their wiring.

``protocol`` (the VecEnv / MotionPrior interfaces), ``on_policy`` (PPO + AMP loop, logging,
checkpoints), ``train`` (named configurations -> runners, collection), ``kuavo`` (the MuJoCo
environment behind the protocol), ``experts`` (expert sources from files), ``prior`` (T-GMP CVAE
training), ``curves`` (plots of a run), ``testing`` (a constructed environment for tests only).
"""
