//! The live view: a run served to Foxglove while it runs, over Foxglove's
//! WebSocket protocol (`foxglove.websocket.v1`, the subset a recording
//! needs: `serverInfo`, `advertise`, `subscribe`/`unsubscribe`, binary
//! message data and the server's `time`).
//!
//! The recorder hands every encoded message to a [`LiveHub`] as well as to
//! the MCAP (the same bytes, schemas and channel ids). Each connected client
//! has its own thread and a bounded queue: a client that cannot keep up
//! loses messages (counted, said once on stderr) and never holds the run
//! back. A client that subscribes gets the last message of the channel at
//! once (so `/robot_description`, `/tf_static` and `/reference_path`, written
//! once at t = 0, reach a viewer that connects later).
//!
//! Only on the loopback address by default (`127.0.0.1:8765`, Foxglove's
//! default connection); no authentication.

use super::encode::SchemaSpec;
use super::LogError;
use base64::Engine as _;
use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::handshake::server::{Request, Response};
use tungstenite::{Message, WebSocket};

/// The subprotocol Foxglove's client asks for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Foxglove's default address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages queued per client before it drops (about 2.5 s of a run's
/// ~1,000 messages per simulated second).
const CLIENT_QUEUE: usize = 2_500;

/// One advertised channel.
#[derive(Clone)]
struct Channel {
    id: u16,
    topic: String,
    schema: SchemaSpec,
}

impl Channel {
    fn advertisement(&self) -> serde_json::Value {
        let schema = match self.schema.encoding {
            // Binary schemas (a protobuf file descriptor set) go as base64.
            "protobuf" => base64::engine::general_purpose::STANDARD.encode(&self.schema.data),
            _ => String::from_utf8_lossy(&self.schema.data).into_owned(),
        };
        serde_json::json!({
            "id": self.id,
            "topic": self.topic,
            "encoding": self.schema.message_encoding,
            "schemaName": self.schema.name,
            "schema": schema,
            "schemaEncoding": self.schema.encoding,
        })
    }
}

/// What a client's thread is sent.
enum Out {
    Advertise(Channel),
    Message {
        channel: u16,
        t_ns: u64,
        data: Arc<[u8]>,
    },
}

struct Client {
    tx: SyncSender<Out>,
    alive: Arc<AtomicBool>,
}

#[derive(Default)]
struct State {
    channels: Vec<Channel>,
    last: BTreeMap<u16, (u64, Arc<[u8]>)>,
    clients: Vec<Client>,
}

/// The server: an accepting thread and one thread per client.
pub struct LiveHub {
    state: Arc<Mutex<State>>,
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    accept: Option<JoinHandle<()>>,
}

impl LiveHub {
    /// Listen on `addr` (`host:port`; port 0 picks a free one, see
    /// [`LiveHub::addr`]).
    pub fn start(addr: &str) -> Result<Arc<LiveHub>, LogError> {
        let listener = TcpListener::bind(addr).map_err(|source| LogError::Io {
            path: addr.into(),
            action: "listening for the live view",
            source,
        })?;
        let bound = listener.local_addr().map_err(|source| LogError::Io {
            path: addr.into(),
            action: "listening for the live view",
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| LogError::Io {
                path: addr.into(),
                action: "listening for the live view",
                source,
            })?;
        let state = Arc::new(Mutex::new(State::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let accept = {
            let (state, stop, dropped) = (state.clone(), stop.clone(), dropped.clone());
            std::thread::Builder::new()
                .name("imstwin-live".into())
                .spawn(move || accept_loop(listener, state, stop, dropped))
                .map_err(|source| LogError::Io {
                    path: addr.into(),
                    action: "starting the live view",
                    source,
                })?
        };
        Ok(Arc::new(LiveHub {
            state,
            addr: bound,
            stop,
            dropped,
            accept: Some(accept),
        }))
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        let mut st = lock(&self.state);
        st.clients.retain(|c| c.alive.load(Ordering::Relaxed));
        st.clients.len()
    }

    /// Messages a slow client missed so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Advertise channel `id` on `topic` to every client (now and later).
    pub fn advertise(&self, id: u16, topic: &str, schema: &SchemaSpec) {
        let ch = Channel {
            id,
            topic: topic.to_string(),
            schema: schema.clone(),
        };
        let mut st = lock(&self.state);
        if st.channels.iter().any(|c| c.id == id) {
            return;
        }
        st.channels.push(ch.clone());
        for c in &st.clients {
            let _ = c.tx.try_send(Out::Advertise(ch.clone()));
        }
    }

    /// Send one encoded message of channel `id` at `t_ns` to the clients
    /// subscribed to it.
    pub fn publish(&self, id: u16, t_ns: u64, data: &[u8]) {
        let data: Arc<[u8]> = Arc::from(data);
        let mut st = lock(&self.state);
        st.last.insert(id, (t_ns, data.clone()));
        st.clients.retain(|c| c.alive.load(Ordering::Relaxed));
        for c in &st.clients {
            match c.tx.try_send(Out::Message {
                channel: id,
                t_ns,
                data: data.clone(),
            }) {
                Ok(()) | Err(TrySendError::Disconnected(_)) => {}
                Err(TrySendError::Full(_)) => {
                    if self.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                        crate::output::eprint(
                            "live view: a client is not keeping up; it misses messages\n",
                        );
                    }
                }
            }
        }
    }
}

impl Drop for LiveHub {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        lock(&self.state).clients.clear();
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

fn lock(m: &Mutex<State>) -> std::sync::MutexGuard<'_, State> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn accept_loop(
    listener: TcpListener,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
) {
    let _ = &dropped;
    let mut workers: Vec<JoinHandle<()>> = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (tx, rx) = mpsc::sync_channel(CLIENT_QUEUE);
                let alive = Arc::new(AtomicBool::new(true));
                // The channels known now, then whatever is advertised later
                // (queued behind them: the order the client sees).
                let (channels, last) = {
                    let mut st = lock(&state);
                    st.clients.push(Client {
                        tx,
                        alive: alive.clone(),
                    });
                    (st.channels.clone(), st.last.clone())
                };
                let (stop, alive2) = (stop.clone(), alive.clone());
                if let Ok(h) = std::thread::Builder::new()
                    .name("imstwin-live-client".into())
                    .spawn(move || {
                        let _ = serve_client(stream, channels, last, rx, &stop);
                        alive2.store(false, Ordering::Relaxed);
                    })
                {
                    workers.push(h);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    for w in workers {
        let _ = w.join();
    }
}

/// The binary `messageData` frame: opcode 1, subscription id, log time [ns],
/// the message.
fn message_frame(sub: u32, t_ns: u64, data: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(13 + data.len());
    f.push(0x01);
    f.extend_from_slice(&sub.to_le_bytes());
    f.extend_from_slice(&t_ns.to_le_bytes());
    f.extend_from_slice(data);
    f
}

/// The binary `time` frame: opcode 2, the server's time [ns].
fn time_frame(t_ns: u64) -> Vec<u8> {
    let mut f = Vec::with_capacity(9);
    f.push(0x02);
    f.extend_from_slice(&t_ns.to_le_bytes());
    f
}

fn serve_client(
    stream: TcpStream,
    mut channels: Vec<Channel>,
    mut latest: BTreeMap<u16, (u64, Arc<[u8]>)>,
    rx: Receiver<Out>,
    stop: &AtomicBool,
) -> Result<(), tungstenite::Error> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    let callback = |req: &Request, mut resp: Response| {
        let asks = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(',').map(str::trim))
            .any(|p| p == SUBPROTOCOL);
        if asks {
            resp.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
            );
        }
        Ok(resp)
    };
    let mut ws: WebSocket<TcpStream> =
        tungstenite::accept_hdr(stream, callback).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => e,
            tungstenite::HandshakeError::Interrupted(_) => {
                tungstenite::Error::Io(std::io::Error::from(ErrorKind::WouldBlock))
            }
        })?;
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_millis(10)))?;
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": format!("imstwin {}", env!("CARGO_PKG_VERSION")),
        "capabilities": ["time"],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", super::meta::unix_ns(std::time::SystemTime::now())),
    });
    ws.send(Message::text(info.to_string()))?;
    if !channels.is_empty() {
        let ads: Vec<_> = channels.iter().map(Channel::advertisement).collect();
        ws.send(Message::text(
            serde_json::json!({"op": "advertise", "channels": ads}).to_string(),
        ))?;
    }
    // channel id -> subscription id
    let mut subs: BTreeMap<u16, u32> = BTreeMap::new();
    let mut last_time = 0u64;
    while !stop.load(Ordering::Relaxed) {
        // What the client asks.
        match ws.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(text.as_str()).unwrap_or_default();
                match v["op"].as_str() {
                    Some("subscribe") => {
                        for s in v["subscriptions"].as_array().into_iter().flatten() {
                            let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64())
                            else {
                                continue;
                            };
                            let ch = ch as u16;
                            if !channels.iter().any(|c| c.id == ch) {
                                continue;
                            }
                            subs.insert(ch, id as u32);
                            if let Some((t, data)) = latest.get(&ch) {
                                ws.send(Message::binary(message_frame(id as u32, *t, data)))?;
                            }
                        }
                    }
                    Some("unsubscribe") => {
                        let ids: Vec<u64> = v["subscriptionIds"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .filter_map(serde_json::Value::as_u64)
                            .collect();
                        subs.retain(|_, s| !ids.contains(&u64::from(*s)));
                    }
                    _ => {}
                }
            }
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e),
        }
        // What the run wrote.
        loop {
            match rx.try_recv() {
                Ok(Out::Advertise(ch)) => {
                    ws.send(Message::text(
                        serde_json::json!({"op": "advertise", "channels": [ch.advertisement()]})
                            .to_string(),
                    ))?;
                    channels.push(ch);
                }
                Ok(Out::Message {
                    channel,
                    t_ns,
                    data,
                }) => {
                    if t_ns > last_time {
                        last_time = t_ns;
                        ws.send(Message::binary(time_frame(t_ns)))?;
                    }
                    if let Some(&sub) = subs.get(&channel) {
                        ws.send(Message::binary(message_frame(sub, t_ns, &data)))?;
                    }
                    latest.insert(channel, (t_ns, data));
                }
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    let _ = ws.close(None);
                    let _ = ws.flush();
                    return Ok(());
                }
            }
        }
        ws.flush()?;
    }
    let _ = ws.close(None);
    let _ = ws.flush();
    Ok(())
}

/// A seekable sink that keeps nothing: the MCAP of a live view that writes
/// no file (its position is tracked so the writer's seeks work).
#[derive(Default)]
pub struct Discard {
    pos: u64,
    len: u64,
}

impl std::io::Write for Discard {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl std::io::Seek for Discard {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        let base = |b: u64, d: i64| {
            b.checked_add_signed(d)
                .ok_or_else(|| std::io::Error::from(ErrorKind::InvalidInput))
        };
        self.pos = match to {
            std::io::SeekFrom::Start(p) => p,
            std::io::SeekFrom::End(d) => base(self.len, d)?,
            std::io::SeekFrom::Current(d) => base(self.pos, d)?,
        };
        Ok(self.pos)
    }
}

impl super::McapSink for Discard {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
