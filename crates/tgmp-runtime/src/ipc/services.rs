//! Opening the runtime's iceoryx2 publish-subscribe services with one shared set of settings.
//!
//! iceoryx2 refuses to open a service whose settings differ from the creator's, so every tgmp
//! process (runtime, perception, simulator bridge, test publishers) opens its services through
//! [`publisher`] and [`subscriber`]: a subscriber buffer of [`BUFFER`] samples that overwrites
//! the oldest when full (a slow reader never blocks a writer), no history, and room for
//! [`Message::MAX_PUBLISHERS`] publishers and [`MAX_SUBSCRIBERS`] subscribers.
//!
//! The runtime's own outputs (`RobotCommand`, `RuntimeStatus`) admit one publisher: a second
//! runtime on the same service names is refused with [`ServiceError::Busy`] before it sends
//! anything. Every [`node`] removes the resources of dead nodes (processes killed without
//! cleaning up, such as a SIGKILLed runtime) when it starts, whatever the iceoryx2 config says,
//! so that a restart on the same service names finds its publisher slot free.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::msg::{
    ElevationMap, OperatorCommand, PointCloud, RobotCommand, RobotState, RuntimeStatus,
};

/// Samples a subscriber buffers; older ones are overwritten.
pub const BUFFER: usize = 8;
/// Publishers a service admits unless its payload says otherwise.
pub const MAX_PUBLISHERS: usize = 2;
/// Subscribers a service admits.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Longest wait for another process's cleanup of the same dead node.
const CLEANUP_TIMEOUT: Duration = Duration::from_millis(500);

/// A payload of the runtime's services.
pub trait Message: Debug + ZeroCopySend + Copy + 'static {
    /// Publishers a service of this payload admits.
    const MAX_PUBLISHERS: usize = MAX_PUBLISHERS;
}

impl Message for RobotState {}
impl Message for ElevationMap {}
impl Message for PointCloud {}
impl Message for OperatorCommand {}
/// Only the runtime commands the motors.
impl Message for RobotCommand {
    const MAX_PUBLISHERS: usize = 1;
}
/// Only the runtime reports its status.
impl Message for RuntimeStatus {
    const MAX_PUBLISHERS: usize = 1;
}

/// Errors opening a service or a port.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The node could not be created.
    #[error("cannot create the iceoryx2 node: {0}")]
    Node(Box<dyn std::error::Error + Send + Sync>),
    /// The service name is invalid.
    #[error("invalid service name `{name}`: {source}")]
    Name {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The service could not be opened or created (for example with incompatible settings or
    /// another payload type).
    #[error("cannot open service `{name}`: {source}")]
    Open {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The service already has as many publishers as it admits: for the runtime's own outputs,
    /// another runtime is running on the same service names.
    #[error(
        "cannot publish on `{name}`: it admits {max} publisher(s) and has them; another \
         tgmp-runtime (or another process) is already running on these service names"
    )]
    Busy {
        /// The name.
        name: String,
        /// The publishers it admits.
        max: usize,
    },
    /// A port could not be created.
    #[error("cannot create a port on `{name}`: {source}")]
    Port {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Sending a sample failed.
    #[error("cannot send on `{name}`: {source}")]
    Send {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Receiving a sample failed.
    #[error("cannot receive on `{name}`: {source}")]
    Receive {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

fn boxed(
    e: impl std::error::Error + Send + Sync + 'static,
) -> Box<dyn std::error::Error + Send + Sync> {
    Box::new(e)
}

/// A node of the inter-process transport (`ipc::Service`) whose `wait` returns an error on
/// SIGINT and SIGTERM.
///
/// # Errors
/// [`ServiceError::Node`].
pub fn node(name: &str) -> Result<Node<ipc::Service>, ServiceError> {
    node_with(name, SignalHandlingMode::HandleTerminationRequests)
}

/// A node that leaves signal handling to its process (for a host such as the Python
/// interpreter, which handles Ctrl-C itself).
///
/// # Errors
/// [`ServiceError::Node`].
pub fn passive_node(name: &str) -> Result<Node<ipc::Service>, ServiceError> {
    node_with(name, SignalHandlingMode::Disabled)
}

fn node_with(name: &str, mode: SignalHandlingMode) -> Result<Node<ipc::Service>, ServiceError> {
    let node_name = NodeName::new(name).map_err(|e| ServiceError::Node(boxed(e)))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(mode)
        .create::<ipc::Service>()
        .map_err(|e| ServiceError::Node(boxed(e)))?;
    // Explicitly, not through iceoryx2's `cleanup-dead-nodes-on-creation` default, which a
    // user's iceoryx2 config can turn off.
    let cleanup = node.blocking_cleanup_dead_nodes(CLEANUP_TIMEOUT);
    if cleanup.failed_cleanups > 0 {
        eprintln!(
            "{name}: {} dead iceoryx2 node(s) could not be cleaned up (permissions?)",
            cleanup.failed_cleanups
        );
    }
    Ok(node)
}

fn open<T: Message>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    ServiceError,
> {
    let service_name: ServiceName = name.try_into().map_err(|e| ServiceError::Name {
        name: name.to_owned(),
        source: boxed(e),
    })?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .history_size(0)
        .subscriber_max_buffer_size(BUFFER)
        .max_publishers(T::MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(|e| ServiceError::Open {
            name: name.to_owned(),
            source: boxed(e),
        })
}

/// A publisher of `T` on the service `name`.
///
/// # Errors
/// [`ServiceError`] naming the service.
pub fn publisher<T: Message>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Publisher<ipc::Service, T, ()>, ServiceError> {
    open::<T>(node, name)?
        .publisher_builder()
        .create()
        .map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => ServiceError::Busy {
                name: name.to_owned(),
                max: T::MAX_PUBLISHERS,
            },
            e => ServiceError::Port {
                name: name.to_owned(),
                source: boxed(e),
            },
        })
}

/// A subscriber of `T` on the service `name`.
///
/// # Errors
/// [`ServiceError`] naming the service.
pub fn subscriber<T: Message>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Subscriber<ipc::Service, T, ()>, ServiceError> {
    open::<T>(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| ServiceError::Port {
            name: name.to_owned(),
            source: boxed(e),
        })
}

/// Loans a sample, copies `value` into it and sends it.
///
/// # Errors
/// [`ServiceError::Send`] naming the service.
pub fn send<T: Message>(
    publisher: &Publisher<ipc::Service, T, ()>,
    name: &str,
    value: &T,
) -> Result<(), ServiceError> {
    let err = |e: Box<dyn std::error::Error + Send + Sync>| ServiceError::Send {
        name: name.to_owned(),
        source: e,
    };
    let sample = publisher.loan_uninit().map_err(|e| err(boxed(e)))?;
    sample
        .write_payload(*value)
        .send()
        .map_err(|e| err(boxed(e)))?;
    Ok(())
}
