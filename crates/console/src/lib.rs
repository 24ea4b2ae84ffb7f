//! The supervisor's web console: a person watches the team and answers every instruction
//! period with *more* / *less* per behaviour, the way the paper's volunteers did.
//!
//! [`Console::start`] serves one page (built into the binary, [`server`]) and streams the
//! newest [`view::Frame`] to every connected page over a WebSocket, at most
//! [`ConsoleConfig::max_rate_hz`] a second; handing a frame over never waits for a page. The
//! pipeline side asks for the person's answers when a period ends ([`Console::take`] in real
//! time, [`Console::await_answer`] in lockstep). Every request needs the run's token
//! ([`access`]); the oldest connected page instructs, the others watch ([`answers::Pages`]).
//! Nothing here knows iceoryx2: the console service (`mpl service console`) wires it to the
//! topics.

pub mod access;
pub mod answers;
pub mod region;
mod server;
pub mod view;

use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::watch;

pub use answers::{Direction, BEHAVIOURS};
pub use view::{Frame, SiteView};

/// How the console serves.
#[derive(Debug, Clone)]
pub struct ConsoleConfig {
    /// Address to listen on.
    pub bind: IpAddr,
    /// Port to listen on (0: any free one).
    pub port: u16,
    /// The token every request must carry.
    pub token: String,
    /// Lockstep: every period waits for the person's "send".
    pub lockstep: bool,
    /// Most frames a second sent to one page.
    pub max_rate_hz: f64,
}

/// Why the console could not start.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The address could not be bound.
    #[error("cannot listen on {addr} (console.bind, console.port): {cause}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        cause: std::io::Error,
    },
    /// The server's thread or runtime could not start.
    #[error("cannot start the console's server: {0}")]
    Server(std::io::Error),
}

/// What the pages and the pipeline share.
pub(crate) struct Shared {
    pub token: String,
    pub lockstep: bool,
    pub min_gap: Duration,
    /// The newest frame, as JSON (empty before the first).
    pub frame: watch::Sender<Arc<str>>,
    /// The site, as JSON (empty before the scene came).
    pub site: watch::Sender<Arc<str>>,
    /// Bumped whenever the answers or the pages change.
    pub version: watch::Sender<u64>,
    pub answers: Mutex<answers::Answers>,
    pub answered: Condvar,
    pub pages: Mutex<answers::Pages>,
}

impl Shared {
    /// Tells every page that the answers or the pages changed.
    pub fn changed(&self) {
        self.version.send_modify(|v| *v += 1);
    }

    /// The console's own state as the page reads it (JSON object).
    pub fn status(&self) -> serde_json::Value {
        let a = self
            .answers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        let pages = self.pages.lock().unwrap_or_else(|e| e.into_inner()).clone();
        serde_json::json!({
            "mode": if self.lockstep { "lockstep" } else { "realtime" },
            "pending": a.pending(),
            "waiting": a.waiting(),
            "instructor": pages.instructor(),
            "pages": pages.connected(),
        })
    }
}

/// A running console: its server thread and what the pipeline hands it.
pub struct Console {
    shared: Arc<Shared>,
    address: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    last_frame: Option<Instant>,
}

impl Console {
    /// Binds the address and starts serving the page in a thread of its own.
    pub fn start(cfg: ConsoleConfig) -> Result<Self, ConsoleError> {
        let addr = SocketAddr::new(cfg.bind, cfg.port);
        let listener = std::net::TcpListener::bind(addr)
            .map_err(|cause| ConsoleError::Bind { addr, cause })?;
        listener
            .set_nonblocking(true)
            .map_err(ConsoleError::Server)?;
        let address = listener.local_addr().map_err(ConsoleError::Server)?;
        let shared = Arc::new(Shared {
            token: cfg.token,
            lockstep: cfg.lockstep,
            min_gap: Duration::from_secs_f64(1.0 / cfg.max_rate_hz.clamp(0.1, 1000.0)),
            frame: watch::Sender::new(Arc::from("")),
            site: watch::Sender::new(Arc::from("")),
            version: watch::Sender::new(0),
            answers: Mutex::new(answers::Answers::new(cfg.lockstep)),
            answered: Condvar::new(),
            pages: Mutex::new(answers::Pages::default()),
        });
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(ConsoleError::Server)?;
        let served = shared.clone();
        let thread = std::thread::Builder::new()
            .name("console-http".into())
            .spawn(move || {
                runtime.block_on(async move {
                    if let Err(e) = server::serve(listener, served, stopped).await {
                        tracing::error!("the console's server stopped: {e}");
                    }
                })
            })
            .map_err(ConsoleError::Server)?;
        Ok(Self {
            shared,
            address,
            stop: Some(stop),
            thread: Some(thread),
            last_frame: None,
        })
    }

    /// The address it listens on.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Hands over the site (pages that connect later get it too).
    pub fn show_site(&self, site: &SiteView) {
        let json = serde_json::to_string(site).unwrap_or_default();
        self.shared.site.send_replace(Arc::from(json));
    }

    /// True when a frame handed over now would reach the pages (at most `max_rate_hz`).
    pub fn frame_due(&self) -> bool {
        self.last_frame
            .is_none_or(|t| t.elapsed() >= self.shared.min_gap)
    }

    /// Hands over the newest frame; never waits for a page.
    pub fn show(&mut self, frame: &Frame) {
        let json = serde_json::to_string(frame).unwrap_or_default();
        self.shared.frame.send_replace(Arc::from(json));
        self.last_frame = Some(Instant::now());
    }

    /// Real time: the running period ended; what the person pressed in it (then cleared).
    pub fn take(&self) -> [i32; 4] {
        let ins = self.lock_answers().take();
        self.shared.changed();
        ins
    }

    /// Lockstep: period `period` ended and waits for the person's "send". Waits at most
    /// `wait`: the answers once sent, else None (call again; the period keeps waiting).
    pub fn await_answer(&self, period: u64, wait: Duration) -> Option<[i32; 4]> {
        let mut a = self.lock_answers();
        if a.waiting() != Some(period) && a.answered_peek() != Some(period) {
            a.ask(period);
            drop(a);
            self.shared.changed();
            a = self.lock_answers();
        }
        let (mut a, _) = self
            .shared
            .answered
            .wait_timeout_while(a, wait, |a| a.answered_peek() != Some(period))
            .unwrap_or_else(|e| e.into_inner());
        let got = a.answered(period);
        drop(a);
        if got.is_some() {
            self.shared.changed();
        }
        got
    }

    /// Presses taken and pages connected now.
    pub fn counts(&self) -> (u64, usize) {
        let presses = self.lock_answers().presses();
        let pages = self
            .shared
            .pages
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .connected();
        (presses, pages)
    }

    fn lock_answers(&self) -> std::sync::MutexGuard<'_, answers::Answers> {
        self.shared
            .answers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
