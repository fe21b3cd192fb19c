//! A ground station on a UDP socket: sends (signed, if it has a key) to the daemon's ground
//! port and reads what comes back.

use super::{decode, encode};
use mavlink::MavHeader;
use mavlink_core::MAVLinkMessageRaw;
use sarpilot::dialect::{MavCmd, MavResult};
use sarpilot::vehicle::{Message, ONBOARD_COMPONENT_ID, Signing};
use std::cell::Cell;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

pub struct GroundStation {
    socket: UdpSocket,
    signing: Option<Signing>,
    sequence: Cell<u8>,
}

impl GroundStation {
    pub fn connect(port: u16) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("binds");
        socket.connect(("127.0.0.1", port)).expect("connects");
        socket
            .set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        Self {
            socket,
            signing: None,
            sequence: Cell::new(0),
        }
    }

    /// Signs every frame with `key` (link id 0), timestamps from the system clock.
    pub fn signed(port: u16, key: [u8; 32]) -> Self {
        Self {
            signing: Some(Signing::new(key, 0, false)),
            ..Self::connect(port)
        }
    }

    /// The frame this station sends for `message`, as 255/190.
    pub fn frame(&self, message: &Message) -> Vec<u8> {
        let Some(signing) = &self.signing else {
            return encode(255, 190, message);
        };
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: self.sequence.replace(self.sequence.get().wrapping_add(1)),
        };
        match signing.frame(header, message) {
            MAVLinkMessageRaw::V2(raw) => raw.raw_bytes().to_vec(),
            MAVLinkMessageRaw::V1(raw) => raw.raw_bytes().to_vec(),
        }
    }

    pub fn send(&self, message: &Message) {
        self.send_bytes(&self.frame(message));
    }

    pub fn send_bytes(&self, bytes: &[u8]) {
        self.socket.send(bytes).expect("sends");
    }

    /// The result of the next COMMAND_ACK for `command`.
    pub fn ack(&self, command: MavCmd) -> MavResult {
        self.expect(Duration::from_secs(3), |m| match m {
            Message::COMMAND_ACK(a) if a.command == command => Some(a.result),
            _ => None,
        })
    }

    /// The first message from component 191 that `pick` accepts, within `timeout`.
    pub fn expect<T>(&self, timeout: Duration, mut pick: impl FnMut(&Message) -> Option<T>) -> T {
        self.within(timeout, &mut pick)
            .unwrap_or_else(|| panic!("nothing expected from the daemon within {timeout:?}"))
    }

    /// Like [`Self::expect`], `None` when nothing came.
    pub fn within<T>(
        &self,
        timeout: Duration,
        mut pick: impl FnMut(&Message) -> Option<T>,
    ) -> Option<T> {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 512];
        while Instant::now() < deadline {
            if let Ok(len) = self.socket.recv(&mut buf)
                && let Some((header, message)) = decode(&buf[..len])
                && header.component_id == ONBOARD_COMPONENT_ID
                && let Some(found) = pick(&message)
            {
                return Some(found);
            }
        }
        None
    }

    /// How many datagrams of any kind arrive within `timeout`.
    pub fn count_datagrams(&self, timeout: Duration) -> usize {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 512];
        let mut count = 0;
        while Instant::now() < deadline {
            if self.socket.recv(&mut buf).is_ok() {
                count += 1;
            }
        }
        count
    }
}
