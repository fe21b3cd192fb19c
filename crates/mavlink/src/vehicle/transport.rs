//! The bytes under a link. Every transport is the mavlink crate's except the UDP server
//! (`udpin`): the crate's answers whoever sent the last datagram, junk included, so any
//! host that can reach the port would take the link's replies (the drone's position, the
//! ACKs). Ours answers one peer, chosen by the link from frames it trusts.

use super::Message;
use mavlink::{AsyncMavConnection, MavHeader};
use mavlink_core::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavlinkReader};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Mutex;
use tokio::net::UdpSocket;

/// The largest datagram MAVLink over UDP uses (one frame is at most 280 bytes; senders may
/// pack several).
const MAX_DATAGRAM: usize = 65_536;

pub enum Transport {
    Crate(mavlink::AsyncConnection<Message>),
    UdpServer(UdpServer),
}

/// A received frame and, for datagram transports, the address it came from.
pub struct Received {
    pub raw: MAVLinkMessageRaw,
    pub from: Option<SocketAddr>,
}

impl Transport {
    /// Opens `url` as the mavlink crate spells it.
    pub async fn open(url: &str) -> Result<Self, String> {
        if let Some(address) = url.strip_prefix("udpin:") {
            let socket = UdpSocket::bind(address)
                .await
                .map_err(|e| format!("cannot listen on {address}: {e}"))?;
            return Ok(Self::UdpServer(UdpServer {
                socket,
                peer: Mutex::new(None),
                pending: tokio::sync::Mutex::new((VecDeque::new(), vec![0; MAX_DATAGRAM])),
            }));
        }
        let mut connection = mavlink::connect_async::<Message>(url)
            .await
            .map_err(|e| e.to_string())?;
        connection.set_protocol_version(mavlink::MavlinkVersion::V2);
        // Accept MAVLink 1 from older radios and autopilots; we always send 2.
        connection.set_allow_recv_any_version(true);
        Ok(Self::Crate(connection))
    }

    /// The next frame whose checksum holds. An error means the transport is broken and
    /// should be reopened.
    pub async fn recv(&self) -> Result<Received, String> {
        match self {
            Self::Crate(connection) => connection
                .recv_raw()
                .await
                .map(|raw| Received { raw, from: None })
                .map_err(|e| e.to_string()),
            Self::UdpServer(server) => server.recv().await,
        }
    }

    pub async fn send_raw(&self, raw: &MAVLinkMessageRaw) -> Result<(), String> {
        match self {
            Self::Crate(connection) => connection
                .send_raw(raw)
                .await
                .map(drop)
                .map_err(|e| e.to_string()),
            Self::UdpServer(server) => server.send(raw_bytes(raw)).await,
        }
    }

    pub async fn send(&self, header: &MavHeader, message: &Message) -> Result<(), String> {
        match self {
            Self::Crate(connection) => connection
                .send(header, message)
                .await
                .map(drop)
                .map_err(|e| e.to_string()),
            Self::UdpServer(server) => {
                let mut raw = MAVLinkV2MessageRaw::new();
                raw.serialize_message(*header, message);
                server.send(raw.raw_bytes()).await
            }
        }
    }

    /// Where replies go, for a UDP server; `None` for every other transport (their peer is
    /// fixed by the URL or the wire).
    pub fn peer(&self) -> Option<SocketAddr> {
        match self {
            Self::Crate(_) => None,
            Self::UdpServer(server) => server.peer(),
        }
    }

    /// Sends replies to `peer` from now on (UDP server only).
    pub fn answer(&self, peer: SocketAddr) {
        if let Self::UdpServer(server) = self {
            server.answer(peer);
        }
    }
}

pub struct UdpServer {
    socket: UdpSocket,
    peer: Mutex<Option<SocketAddr>>,
    /// Frames of the last datagram not yet handed out (a sender may pack several), and the
    /// receive buffer.
    pending: tokio::sync::Mutex<(VecDeque<Received>, Vec<u8>)>,
}

impl UdpServer {
    async fn recv(&self) -> Result<Received, String> {
        let mut guard = self.pending.lock().await;
        let (pending, buffer) = &mut *guard;
        loop {
            if let Some(frame) = pending.pop_front() {
                return Ok(frame);
            }
            let (length, from) = self
                .socket
                .recv_from(buffer)
                .await
                .map_err(|e| e.to_string())?;
            pending.extend(frames_in(&buffer[..length]).map(|raw| Received {
                raw,
                from: Some(from),
            }));
        }
    }

    async fn send(&self, bytes: &[u8]) -> Result<(), String> {
        // No trusted peer yet: nobody to answer, as with a UDP server nobody has written to.
        let Some(peer) = self.peer() else {
            return Ok(());
        };
        self.socket
            .send_to(bytes, peer)
            .await
            .map(drop)
            .map_err(|e| e.to_string())
    }

    fn peer(&self) -> Option<SocketAddr> {
        *self
            .peer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn answer(&self, peer: SocketAddr) {
        let mut slot = self
            .peer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if *slot != Some(peer) {
            log::info!("now answering {peer}");
            *slot = Some(peer);
        }
    }
}

/// The frames whose checksums hold in one datagram, MAVLink 1 or 2; bytes between them are
/// skipped. A frame never spans datagrams, so junk in one cannot swallow the next.
pub fn frames_in(datagram: &[u8]) -> impl Iterator<Item = MAVLinkMessageRaw> + '_ {
    let mut reader = MavlinkReader::new(datagram);
    std::iter::from_fn(move || reader.read_any_raw_message::<Message>().ok())
}

pub fn raw_bytes(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(v1) => v1.raw_bytes(),
        MAVLinkMessageRaw::V2(v2) => v2.raw_bytes(),
    }
}
