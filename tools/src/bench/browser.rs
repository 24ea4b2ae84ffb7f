//! A real browser for the console: Debian's headless Chromium driven over WebDriver
//! (chromedriver, `fantoccini`), in a profile of its own, killed when dropped. Used by
//! `mpl bench console` and by the console's tests (tests/console.rs includes this file), which
//! use more of it than the benchmark does.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};

/// A port free right now on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// chromedriver and one browser session.
pub struct Browser {
    driver: Child,
    /// The WebDriver session.
    pub client: Client,
    /// The tokio runtime the session runs on.
    pub rt: tokio::runtime::Runtime,
}

impl Browser {
    /// Starts chromedriver and a headless Chromium whose profile lives in `dir`.
    pub fn start(dir: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let port = free_port();
        let mut driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting chromedriver (Debian's chromium-driver: run tools/deps)")?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let t0 = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            if t0.elapsed() > Duration::from_secs(20) {
                let _ = driver.kill();
                let _ = driver.wait();
                anyhow::bail!("chromedriver did not listen on port {port} within 20 s");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let profile = dir.join("chromium-profile");
        let caps = serde_json::json!({
            "goog:chromeOptions": {
                "binary": "/usr/bin/chromium",
                "args": [
                    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--window-size=1500,1000",
                    format!("--user-data-dir={}", profile.display()),
                ]
            }
        });
        let caps = caps.as_object().unwrap().clone().into_iter().collect();
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        let client = rt.block_on(
            ClientBuilder::new(connector)
                .capabilities(caps)
                .connect(&format!("http://127.0.0.1:{port}")),
        );
        match client {
            Ok(client) => Ok(Self { driver, client, rt }),
            Err(e) => {
                let _ = driver.kill();
                let _ = driver.wait();
                anyhow::bail!("no Chromium session (/usr/bin/chromium, Debian's chromium): {e}")
            }
        }
    }

    /// Opens `url` in the current window.
    pub fn goto(&self, url: &str) -> anyhow::Result<()> {
        Ok(self.rt.block_on(self.client.goto(url))?)
    }

    /// The attribute `name` of the first element matching `css` (None: no such element or
    /// attribute).
    pub fn attr(&self, css: &str, name: &str) -> Option<String> {
        self.rt.block_on(async {
            let e = self.client.find(Locator::Css(css)).await.ok()?;
            e.attr(name).await.ok().flatten()
        })
    }

    /// The text of the first element matching `css`.
    pub fn text(&self, css: &str) -> String {
        self.rt.block_on(async {
            let e = self.client.find(Locator::Css(css)).await.unwrap();
            e.text().await.unwrap()
        })
    }

    /// Types `keys` into the page (as a person's key presses, one after another).
    pub fn keys(&self, keys: &str) {
        self.rt.block_on(async {
            let body = self.client.find(Locator::Css("body")).await.unwrap();
            body.send_keys(keys).await.unwrap();
        })
    }

    /// Waits until `cond` holds (checked every 20 ms) or `limit` passes.
    pub fn until(&self, limit: Duration, mut cond: impl FnMut(&Self) -> bool) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if cond(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }

    /// The value of the script `js` (a function body that returns it).
    pub fn eval(&self, js: &str) -> serde_json::Value {
        self.rt
            .block_on(self.client.execute(js, vec![]))
            .unwrap_or_default()
    }

    /// Writes a screenshot of the page to `path`.
    pub fn screenshot(&self, path: &Path) {
        let png = self.rt.block_on(self.client.screenshot()).unwrap();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, png).unwrap();
    }

    /// Opens a second window on `url` and makes it current; returns the first's handle.
    pub fn new_window(&self, url: &str) -> fantoccini::wd::WindowHandle {
        self.rt.block_on(async {
            let first = self.client.window().await.unwrap();
            let w = self.client.new_window(true).await.unwrap();
            self.client.switch_to_window(w.handle).await.unwrap();
            self.client.goto(url).await.unwrap();
            first
        })
    }

    /// Closes the current window and switches to `to`.
    pub fn close_window_to(&self, to: fantoccini::wd::WindowHandle) {
        self.rt.block_on(async {
            self.client.close_window().await.unwrap();
            self.client.switch_to_window(to).await.unwrap();
        })
    }

    /// Switches to window `to`; returns the current one.
    pub fn switch(&self, to: fantoccini::wd::WindowHandle) -> fantoccini::wd::WindowHandle {
        self.rt.block_on(async {
            let here = self.client.window().await.unwrap();
            self.client.switch_to_window(to).await.unwrap();
            here
        })
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.rt.block_on(self.client.clone().close());
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Where screenshots are kept: `MPL_TEST_ARTIFACTS`, else `target/test-artifacts`.
pub fn artifacts() -> std::path::PathBuf {
    std::env::var_os("MPL_TEST_ARTIFACTS")
        .map(Into::into)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("target")
                .join("test-artifacts")
        })
}
