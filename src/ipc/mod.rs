//! On-board inputs and outputs over iceoryx2 (zero-copy shared memory):
//!
//! - `<root>/observer-reports`: [`ObserverReport`]s from other processes (a radio bridge, a
//!   script, `sarpilot report --via ipc`);
//! - `<root>/detections`: [`Detection`]s from a vision pipeline that places its own;
//! - `<root>/image-detections`: [`ImageDetection`]s, boxes in a camera frame, which the
//!   daemon places on the ground from the vehicle's pose at the frame's time;
//! - `<root>/status`: our [`SearchStatus`], once a second, for local tools.
//!
//! Each input is a publish-subscribe service plus an event service of the same name: a
//! publisher sends, then notifies, and the daemon's bridge thread wakes at once (a WaitSet,
//! no polling). iceoryx2 has no async API, so the bridge is a thread of its own that hands
//! inputs to the daemon's gate.
//!
//! iceoryx2 delivers a publisher's samples only once the subscriber has connected to it,
//! which the bridge does when it wakes and once a second, just before it publishes status.
//! A long-lived publisher (a radio bridge) needs nothing more; a one-shot sender creates its
//! publisher, waits for a status sample (so the daemon has connected), sends, and stays until
//! the status counts the report, since a publisher's samples go when it exits.

use crate::report::{Detection, ImageDetection, ObserverReport, SearchStatus};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

pub const REPORTS: &str = "observer-reports";
pub const DETECTIONS: &str = "detections";
pub const IMAGE_DETECTIONS: &str = "image-detections";
pub const STATUS: &str = "status";

/// The host's CLOCK_MONOTONIC in microseconds: the clock of
/// [`ImageDetection::frame_time_us`], shared by every process on the board.
pub fn monotonic_us() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    let seconds = u64::try_from(t.tv_sec).unwrap_or(0);
    let micros = u64::try_from(t.tv_nsec).unwrap_or(0) / 1_000;
    seconds.saturating_mul(1_000_000).saturating_add(micros)
}

/// Publishers per input service: a radio bridge, a vision pipeline, scripts.
const MAX_PUBLISHERS: usize = 16;
/// Samples a subscriber holds before the oldest is dropped.
const BUFFER: usize = 64;

/// A core type as iceoryx2 carries it. The core crate knows nothing of iceoryx2, so its
/// `#[repr(C)]` types travel in this transparent wrapper, under the type names other
/// languages' definitions use.
#[repr(transparent)]
#[derive(Debug, Clone, Copy)]
pub struct Shared<T: Plain>(pub T);

/// A type whose bytes mean the same in every process that maps them.
///
/// # Safety
/// The type must be `#[repr(C)]` and hold only numbers and arrays of numbers: no pointers,
/// references, or heap data. `TYPE_NAME` must name that exact layout.
pub unsafe trait Plain: Copy + std::fmt::Debug + 'static {
    const TYPE_NAME: &'static str;
}

// SAFETY: `#[repr(C)]`, fields u64, u32, i32 and f32 only.
unsafe impl Plain for ObserverReport {
    const TYPE_NAME: &'static str = "sarpilot::ObserverReport";
}
// SAFETY: `#[repr(C)]`, fields u64, u32, i32 and f32 only.
unsafe impl Plain for Detection {
    const TYPE_NAME: &'static str = "sarpilot::Detection";
}
// SAFETY: `#[repr(C)]`, fields u64, u32 and f32 only, no padding (see its layout test).
unsafe impl Plain for ImageDetection {
    const TYPE_NAME: &'static str = "sarpilot::ImageDetection";
}
// SAFETY: `#[repr(C)]`, fields u32, u8, [u8; 3], i32 and f32 only.
unsafe impl Plain for SearchStatus {
    const TYPE_NAME: &'static str = "sarpilot::SearchStatus";
}

// SAFETY: iceoryx2 asks for a self-contained `#[repr(C)]` layout that every process agrees
// on, which `Plain` guarantees of `T`; `Shared<T>` has `T`'s layout (transparent).
unsafe impl<T: Plain> ZeroCopySend for Shared<T> {
    unsafe fn type_name() -> &'static str {
        T::TYPE_NAME
    }
}

#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 {what}: {reason}")]
pub struct IpcError {
    what: String,
    reason: String,
}

fn error(what: impl Into<String>) -> impl FnOnce(String) -> IpcError {
    let what = what.into();
    move |reason| IpcError { what, reason }
}

/// `<root>/<name>` as an iceoryx2 service name.
pub fn service_name(root: &str, name: &str) -> Result<ServiceName, IpcError> {
    let full = format!("{root}/{name}");
    ServiceName::new(&full).map_err(|e| error(format!("service name {full:?}"))(e.to_string()))
}

/// A node that leaves signals (SIGTERM, SIGINT) to its host process, with its files under
/// `directory` (`[ipc] directory`; empty: iceoryx2's own default, `/tmp/iceoryx2`). Every
/// process that talks to the daemon must use the same directory.
pub fn node(directory: &str) -> Result<Node<ipc::Service>, IpcError> {
    // iceoryx2 prints its own log to the console; only its errors belong in ours.
    set_log_level(LogLevel::Error);
    let mut builder = NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled);
    if !directory.is_empty() {
        let mut config = Config::global_config().clone();
        config.global.set_root_path(&root_path(directory)?);
        builder = builder.config(&config);
    }
    builder
        .create::<ipc::Service>()
        .map_err(|e| error("node")(e.to_string()))
}

/// iceoryx2's root path: absolute, ending in a separator.
fn root_path(directory: &str) -> Result<Path, IpcError> {
    if !directory.starts_with('/') {
        return Err(error("directory")(format!("{directory:?} is not absolute")));
    }
    let with_separator = format!("{}/", directory.trim_end_matches('/'));
    Path::new(with_separator.as_bytes())
        .map_err(|e| error(format!("directory {directory:?}"))(e.to_string()))
}

/// One input: samples and the event that announces them.
pub struct Input<T: Plain> {
    pub subscriber: Subscriber<ipc::Service, Shared<T>, ()>,
    pub listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

/// A sender of one input type: publish, then notify.
pub struct Sender<T: Plain> {
    publisher: Publisher<ipc::Service, Shared<T>, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Plain> Sender<T> {
    pub fn open(node: &Node<ipc::Service>, root: &str, name: &str) -> Result<Self, IpcError> {
        let service = service_name(root, name)?;
        let what = format!("{root}/{name}");
        let pubsub = open_pubsub::<Shared<T>>(node, &service, &what)?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(|e| error(format!("{what} publisher"))(e.to_string()))?;
        let notifier = open_event(node, &service, &what)?
            .notifier_builder()
            .create()
            .map_err(|e| error(format!("{what} notifier"))(e.to_string()))?;
        Ok(Self {
            publisher,
            notifier,
        })
    }

    /// Sends one sample; returns how many subscribers got it.
    pub fn send(&self, value: T) -> Result<usize, IpcError> {
        let delivered = self
            .publisher
            .send_copy(Shared(value))
            .map_err(|e| error("send")(e.to_string()))?;
        self.notifier
            .notify()
            .map_err(|e| error("notify")(e.to_string()))?;
        Ok(delivered)
    }
}

impl<T: Plain> Input<T> {
    pub fn open(node: &Node<ipc::Service>, root: &str, name: &str) -> Result<Self, IpcError> {
        let service = service_name(root, name)?;
        let what = format!("{root}/{name}");
        let subscriber = open_pubsub::<Shared<T>>(node, &service, &what)?
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| error(format!("{what} subscriber"))(e.to_string()))?;
        let listener = open_event(node, &service, &what)?
            .listener_builder()
            .create()
            .map_err(|e| error(format!("{what} listener"))(e.to_string()))?;
        Ok(Self {
            subscriber,
            listener,
        })
    }

    /// Takes every waiting sample (and clears the wake-up).
    pub fn drain(&self, mut each: impl FnMut(&T)) -> Result<(), IpcError> {
        let _ = self.listener.try_wait(|_| {});
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => each(&sample.payload().0),
                Ok(None) => return Ok(()),
                Err(e) => return Err(error("receive")(e.to_string())),
            }
        }
    }
}

/// The status publisher: local tools subscribe to `<root>/status` and get the latest at once.
pub fn status_publisher(
    node: &Node<ipc::Service>,
    root: &str,
) -> Result<Publisher<ipc::Service, Shared<SearchStatus>, ()>, IpcError> {
    status_service(node, root)?
        .publisher_builder()
        .create()
        .map_err(|e| error(format!("{root}/{STATUS} publisher"))(e.to_string()))
}

/// A subscriber to the daemon's status; each sample's payload is `Shared(status)`.
pub type StatusSubscriber = Subscriber<ipc::Service, Shared<SearchStatus>, ()>;

/// A subscriber to `<root>/status`, for tools and tests.
pub fn status_subscriber(
    node: &Node<ipc::Service>,
    root: &str,
) -> Result<StatusSubscriber, IpcError> {
    status_service(node, root)?
        .subscriber_builder()
        .buffer_size(BUFFER)
        .create()
        .map_err(|e| error(format!("{root}/{STATUS} subscriber"))(e.to_string()))
}

fn status_service(
    node: &Node<ipc::Service>,
    root: &str,
) -> Result<PubSub<Shared<SearchStatus>>, IpcError> {
    node.service_builder(&service_name(root, STATUS)?)
        .publish_subscribe::<Shared<SearchStatus>>()
        .history_size(1)
        .subscriber_max_buffer_size(BUFFER)
        .max_publishers(1)
        .max_subscribers(16)
        .open_or_create()
        .map_err(|e| error(format!("{root}/{STATUS} service"))(e.to_string()))
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

fn open_pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    service: &ServiceName,
    what: &str,
) -> Result<PubSub<T>, IpcError> {
    node.service_builder(service)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .subscriber_max_buffer_size(BUFFER)
        .open_or_create()
        .map_err(|e| error(format!("{what} service"))(e.to_string()))
}

fn open_event(
    node: &Node<ipc::Service>,
    service: &ServiceName,
    what: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    node.service_builder(service)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .open_or_create()
        .map_err(|e| error(format!("{what} event"))(e.to_string()))
}

/// How often the bridge publishes status and looks at its stop flag.
pub const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// The inputs the bridge serves, as callbacks.
pub trait Sink: Send + Sync {
    fn report(&self, report: &ObserverReport);
    fn detection(&self, detection: &Detection);
    fn image_detection(&self, detection: &ImageDetection);
    fn status(&self) -> SearchStatus;
}

/// The daemon's iceoryx2 thread. Dropping it stops the thread (within [`STATUS_PERIOD`]).
pub struct Bridge {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Bridge {
    /// Opens the services and starts the thread; fails if the services cannot be opened.
    pub fn start(
        directory: &str,
        root: &str,
        sink: std::sync::Arc<dyn Sink>,
    ) -> Result<Self, IpcError> {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let (opened, started) = std::sync::mpsc::channel();
        let (directory, root) = (directory.to_string(), root.to_string());
        let stopping = stop.clone();
        let thread = std::thread::Builder::new()
            .name("sarpilot-ipc".into())
            .spawn(move || {
                let setup = (|| {
                    let node = node(&directory)?;
                    let reports = Input::<ObserverReport>::open(&node, &root, REPORTS)?;
                    let detections = Input::<Detection>::open(&node, &root, DETECTIONS)?;
                    let images = Input::<ImageDetection>::open(&node, &root, IMAGE_DETECTIONS)?;
                    let status = status_publisher(&node, &root)?;
                    Ok::<_, IpcError>((
                        node,
                        Inputs {
                            reports,
                            detections,
                            images,
                        },
                        status,
                    ))
                })();
                let (_node, inputs, status) = match setup {
                    Ok(parts) => {
                        let _ = opened.send(Ok(()));
                        parts
                    }
                    Err(e) => {
                        let _ = opened.send(Err(e));
                        return;
                    }
                };
                let result = serve(&inputs, &status, sink.as_ref(), || {
                    stopping.load(Ordering::Relaxed)
                });
                if let Err(e) = result {
                    log::error!("iceoryx2 bridge stopped: {e}");
                }
            })
            .map_err(|e| error("thread")(e.to_string()))?;
        match started.recv() {
            Ok(Ok(())) => Ok(Self {
                stop,
                thread: Some(thread),
            }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(error("thread")("ended during set-up".into())),
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The services the bridge listens to.
struct Inputs {
    reports: Input<ObserverReport>,
    detections: Input<Detection>,
    images: Input<ImageDetection>,
}

impl Inputs {
    fn drain_all(&self, sink: &dyn Sink) -> Result<(), IpcError> {
        self.reports.drain(|r| sink.report(r))?;
        self.detections.drain(|d| sink.detection(d))?;
        self.images.drain(|d| sink.image_detection(d))
    }
}

fn serve(
    inputs: &Inputs,
    status: &Publisher<ipc::Service, Shared<SearchStatus>, ()>,
    sink: &dyn Sink,
    stopped: impl Fn() -> bool,
) -> Result<(), IpcError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    let Inputs {
        reports,
        detections,
        images,
    } = inputs;
    let reports_guard = waitset
        .attach_notification(&reports.listener)
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    let detections_guard = waitset
        .attach_notification(&detections.listener)
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    let images_guard = waitset
        .attach_notification(&images.listener)
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    let tick = waitset
        .attach_interval(STATUS_PERIOD)
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    // A failed receive belongs to one input and one wake-up (iceoryx2 fails it while any one
    // publisher's connection cannot be made): logged, at most every ERROR_LOG_EVERY, and the
    // bridge goes on, so no other input and no later sample is lost to it.
    let mut last_logged: Option<std::time::Instant> = None;
    let mut unlogged = 0u64;
    let on_event = |id: WaitSetAttachmentId<ipc::Service>| {
        let drained = if id.has_event_from(&reports_guard) {
            reports.drain(|r| sink.report(r))
        } else if id.has_event_from(&detections_guard) {
            detections.drain(|d| sink.detection(d))
        } else if id.has_event_from(&images_guard) {
            images.drain(|d| sink.image_detection(d))
        } else if id.has_event_from(&tick) {
            if stopped() {
                return CallbackProgression::Stop;
            }
            // A publisher that sends without notifying is still heard, once a second.
            inputs.drain_all(sink).and_then(|()| {
                status
                    .send_copy(Shared(sink.status()))
                    .map(drop)
                    .map_err(|e| error("status")(e.to_string()))
            })
        } else {
            Ok(())
        };
        if let Err(e) = drained {
            if last_logged.is_none_or(|at| at.elapsed() >= ERROR_LOG_EVERY) {
                log::warn!("iceoryx2: {e} (and {unlogged} more since the last such line)");
                last_logged = Some(std::time::Instant::now());
                unlogged = 0;
            } else {
                unlogged += 1;
            }
        }
        CallbackProgression::Continue
    };
    waitset
        .wait_and_process(on_event)
        .map_err(|e| error("waitset")(format!("{e:?}")))?;
    Ok(())
}

/// The least time between two log lines about failed receives.
const ERROR_LOG_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, size_of};

    /// A C or C++ program maps the core type itself (its layout is tested next to it, in
    /// `report`): the wrapper adds no byte and no alignment, and each type travels under the
    /// name other languages' definitions give it.
    fn carried_as<T: Plain>(name: &str) {
        assert_eq!(size_of::<Shared<T>>(), size_of::<T>(), "{name}: size");
        assert_eq!(
            align_of::<Shared<T>>(),
            align_of::<T>(),
            "{name}: alignment"
        );
        assert_eq!(T::TYPE_NAME, name);
        // SAFETY: `type_name` only returns the name; it reads and writes nothing.
        assert_eq!(unsafe { <Shared<T> as ZeroCopySend>::type_name() }, name);
    }

    #[test]
    fn shared_types_have_the_core_layouts_and_the_c_names() {
        carried_as::<ObserverReport>("sarpilot::ObserverReport");
        carried_as::<Detection>("sarpilot::Detection");
        carried_as::<SearchStatus>("sarpilot::SearchStatus");
    }
}
