//! Messages for the operator's terminal, printed by a thread of their own so that no control
//! tick waits on stderr or allocates a line of text.
//!
//! The loop hands each notice over a bounded channel whose buffer is allocated once, at start;
//! a notice that finds the channel full is counted, not waited for, and the count is printed
//! when the reporter finishes.

use std::io::Write;
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use crate::state_machine::{Transition, fault};

use super::services::ServiceError;

/// Notices the channel holds before the loop drops new ones.
pub const CAPACITY: usize = 256;

/// One line for the terminal.
#[derive(Debug)]
pub enum Notice {
    /// A mode transition (printed only by a verbose reporter).
    Transition(Transition),
    /// A command or status message that could not be sent.
    SendFailed(ServiceError),
}

/// The printing thread and the loop's end of its channel.
#[derive(Debug)]
pub struct Reporter {
    sender: Option<SyncSender<Notice>>,
    thread: Option<JoinHandle<()>>,
    verbose: bool,
    dropped: u64,
}

impl Reporter {
    /// Starts the printing thread; `verbose` also prints every transition.
    ///
    /// # Errors
    /// The OS error when the thread cannot be started.
    pub fn start(verbose: bool) -> std::io::Result<Self> {
        let (sender, receiver) = mpsc::sync_channel(CAPACITY);
        let thread = std::thread::Builder::new()
            .name("tgmp-notices".into())
            .spawn(move || print_all(&receiver, &mut std::io::stderr()))?;
        Ok(Self {
            sender: Some(sender),
            thread: Some(thread),
            verbose,
            dropped: 0,
        })
    }

    /// Hands a transition to the thread when verbose; never blocks.
    pub fn transition(&mut self, t: &Transition) {
        if self.verbose {
            self.send(Notice::Transition(*t));
        }
    }

    /// Hands a send failure to the thread; never blocks.
    pub fn send_failed(&mut self, e: ServiceError) {
        self.send(Notice::SendFailed(e));
    }

    fn send(&mut self, notice: Notice) {
        if let Some(sender) = &self.sender {
            match sender.try_send(notice) {
                Ok(()) => {}
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
            }
        }
    }

    /// Notices that found the channel full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Prints what is queued, stops the thread and reports dropped notices.
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.sender = None;
        if let Some(thread) = self.thread.take() {
            // The thread only prints; a panic there (a closed stderr) leaves nothing to clean up.
            let _ = thread.join();
        }
        if self.dropped > 0 {
            eprintln!(
                "tgmp-runtime: {} terminal notices dropped (more than {CAPACITY} queued)",
                self.dropped
            );
        }
        self.dropped = 0;
    }
}

impl Drop for Reporter {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Writes one line per notice to `out` until the loop's end of the channel is dropped; a write
/// error (a closed terminal) is ignored, the loop must not depend on it.
fn print_all(receiver: &Receiver<Notice>, out: &mut impl Write) {
    while let Ok(notice) = receiver.recv() {
        let _ = match notice {
            Notice::Transition(t) => writeln!(
                out,
                "tgmp-runtime: {} -> {} ({}; faults: {})",
                t.from.name(),
                t.to.name(),
                t.reason.name(),
                fault::names(t.faults).collect::<Vec<_>>().join(", ")
            ),
            Notice::SendFailed(e) => writeln!(out, "tgmp-runtime: {e}"),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state_machine::{Mode, TransitionReason};

    fn transition() -> Transition {
        Transition {
            from: Mode::Standing,
            to: Mode::Walking,
            reason: TransitionReason::OperatorStart,
            faults: 0,
        }
    }

    #[test]
    fn a_full_channel_drops_and_counts_instead_of_blocking() {
        let (sender, receiver) = mpsc::sync_channel(CAPACITY);
        let mut reporter = Reporter {
            sender: Some(sender),
            thread: None,
            verbose: true,
            dropped: 0,
        };
        for _ in 0..CAPACITY + 7 {
            reporter.transition(&transition());
        }
        assert_eq!(reporter.dropped(), 7);
        assert_eq!(receiver.try_iter().count(), CAPACITY);
    }

    #[test]
    fn a_quiet_reporter_queues_no_transitions_but_every_failure() {
        let (sender, receiver) = mpsc::sync_channel(CAPACITY);
        let mut reporter = Reporter {
            sender: Some(sender),
            thread: None,
            verbose: false,
            dropped: 0,
        };
        reporter.transition(&transition());
        reporter.send_failed(ServiceError::Busy {
            name: "tgmp/robot/command".into(),
            max: 1,
        });
        let queued: Vec<_> = receiver.try_iter().collect();
        assert!(matches!(queued.as_slice(), [Notice::SendFailed(_)]));
        assert_eq!(reporter.dropped(), 0);
    }

    #[test]
    fn every_queued_notice_is_printed_once_the_loop_lets_go() {
        let (sender, receiver) = mpsc::sync_channel(CAPACITY);
        let mut reporter = Reporter {
            sender: Some(sender),
            thread: None,
            verbose: true,
            dropped: 0,
        };
        reporter.transition(&transition());
        reporter.send_failed(ServiceError::Busy {
            name: "tgmp/robot/command".into(),
            max: 1,
        });
        reporter.finish();
        let mut out = Vec::new();
        print_all(&receiver, &mut out);
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2, "{text}");
        assert!(
            lines[0].starts_with("tgmp-runtime: standing -> walking ("),
            "{text}"
        );
        assert!(lines[1].contains("tgmp/robot/command"), "{text}");
    }

    #[test]
    fn the_started_thread_ends_when_the_reporter_finishes() {
        let mut reporter = Reporter::start(true).unwrap();
        reporter.transition(&transition());
        assert_eq!(reporter.dropped(), 0);
        reporter.finish();
    }
}
