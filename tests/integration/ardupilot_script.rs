//! The ArduPilot companion-loss script (`deploy/ardupilot/sarpilot_companion_loss.lua`) under
//! the distribution's Lua 5.4, with the scripting engines of ArduPilot 4.5, 4.6 and 4.7 stubbed
//! as strictly as their sources define them (`tests/ardupilot/companion_loss.lua`), fed the
//! heartbeat sarpilot really sends.

use sarpilot::vehicle::{LinkConfig, VehicleLink};
use std::process::Command;
use std::time::Duration;

/// The first HEARTBEAT frame our link sends, as it goes on the wire.
async fn sarpilot_heartbeat_frame() -> Vec<u8> {
    let socket = tokio::net::UdpSocket::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let port = socket.local_addr().expect("local address").port();
    let _link = VehicleLink::start(LinkConfig::new(format!("udpout:127.0.0.1:{port}")));
    let mut buffer = [0u8; 300];
    tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let (len, _) = socket.recv_from(&mut buffer).await.expect("receive");
            let frame = &buffer[..len];
            // MAVLink 2: magic 0xFD, msgid (bytes 7..10) 0 = HEARTBEAT
            if frame.len() > 10 && frame[0] == 0xFD && frame[7..10] == [0, 0, 0] {
                return frame.to_vec();
            }
        }
    })
    .await
    .expect("a heartbeat within 10 s")
}

#[tokio::test]
async fn the_companion_loss_script_passes_its_tests_under_lua() {
    let frame = sarpilot_heartbeat_frame().await;
    let hex: String = frame.iter().map(|b| format!("{b:02x}")).collect();
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("lua5.4")
        .arg(format!("{root}/tests/ardupilot/companion_loss.lua"))
        .arg(format!(
            "{root}/deploy/ardupilot/sarpilot_companion_loss.lua"
        ))
        .arg(hex)
        .output()
        .expect("lua5.4 runs (bash .ci/setup installs it)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The suite ran all its cases against each release's engine, this one among them.
    for release in ["4.5", "4.6", "4.7"] {
        assert!(
            stdout.contains(&format!("ok     {release} sarpilot's own heartbeat")),
            "{stdout}"
        );
    }
    assert!(stdout.contains(" 0 failed"), "{stdout}");
}
