"""tgmp_train.modules: networks (actor-critic, discriminator, the T-GMP CVAE)."""

from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig, CVAEOutput, TerrainEncoder

__all__ = ["CVAEConfig", "CVAEOutput", "TGMPCVAE", "TerrainEncoder"]
