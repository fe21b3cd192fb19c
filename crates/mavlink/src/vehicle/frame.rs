//! A received message together with its bytes: signature checks need the frame as sent.

use super::Message;
use mavlink::MavHeader;
use mavlink_core::{MAVLinkMessageRaw, Message as _};

pub struct Frame {
    pub header: MavHeader,
    pub message: Message,
    pub raw: MAVLinkMessageRaw,
    /// The sender's address, on datagram transports.
    pub from: Option<std::net::SocketAddr>,
}

impl Frame {
    /// Parses a frame whose checksum the reader has already verified.
    pub fn decode(raw: MAVLinkMessageRaw) -> Result<Self, mavlink_core::error::ParserError> {
        let message = Message::parse(raw.version(), raw.message_id(), raw.payload())?;
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        Ok(Self {
            header,
            message,
            raw,
            from: None,
        })
    }
}
