//! The live view (`gaitflow run … --live`): a WebSocket client on localhost speaks the
//! Foxglove WebSocket protocol (JSON `advertise` and `subscribe`, binary message data: opcode
//! 0x01, u32 subscription id, u64 log time, payload; the SDK's server negotiates the
//! subprotocol under its current name `foxglove.sdk.v1` and refuses the older
//! `foxglove.websocket.v1`)
//! to the server the CLI starts, and gets exactly what the recording holds; recordings made
//! with a live view are byte-identical to recordings made without; a stalled client does not
//! hold up the run (the step-time distributions are printed, not asserted).

use gaitflow::live::{LiveOptions, LiveServer};
use gaitflow_framework::{McapRecorder, Program, RealTimeOptions, RunOptions, build, load_file};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::net::TcpStream;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tungstenite::{ClientRequestBuilder, Message, WebSocket};

/// Counts allocations on rate-group threads after their first release (as tests/realtime.rs
/// does), while `ARMED`; the tests that run the real-time runner take `SERIAL` so that only
/// one of them runs at a time.
struct Counting;
static ARMED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
static AFTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
static SERIAL: Mutex<()> = Mutex::new(());

unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count();
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

fn count() {
    use std::sync::atomic::Ordering::Relaxed;
    if ARMED.load(Relaxed) && gaitflow_framework::rt::control_thread_releases().is_some_and(|r| r > 0) {
        AFTER.fetch_add(1, Relaxed);
    }
}

#[global_allocator]
static A: Counting = Counting;

fn graph(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

fn program(name: &str, set: &[&str]) -> Program {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    build(load_file(&graph(name), &set).unwrap_or_else(|e| panic!("{e}")), &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"))
}

fn local(port: u16) -> LiveOptions {
    LiveOptions { addr: format!("127.0.0.1:{port}").parse().unwrap(), ..Default::default() }
}

type Ws = WebSocket<TcpStream>;

/// Connects with the Foxglove subprotocol and reads `serverInfo` and the advertisements of
/// all `n` channels: topic → advertised channel.
fn connect(addr: std::net::SocketAddr, n: usize) -> (Ws, Value, BTreeMap<String, Value>) {
    let stream = TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let req = ClientRequestBuilder::new(format!("ws://{addr}").parse().unwrap()).with_sub_protocol("foxglove.sdk.v1");
    let (mut ws, resp) = tungstenite::client(req, stream).unwrap_or_else(|e| panic!("handshake: {e}"));
    assert_eq!(resp.headers().get("sec-websocket-protocol").and_then(|v| v.to_str().ok()), Some("foxglove.sdk.v1"));
    let mut info = Value::Null;
    let mut channels = BTreeMap::new();
    while info.is_null() || channels.len() < n {
        match ws
            .read()
            .unwrap_or_else(|e| panic!("reading the advertisements ({} of {n} channels; server info {info}): {e}", channels.len()))
        {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().unwrap() {
                            channels.insert(c["topic"].as_str().unwrap().to_string(), c.clone());
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(_) => panic!("message data before any subscription"),
            _ => {}
        }
    }
    (ws, info, channels)
}

fn subscribe(ws: &mut Ws, subs: &[(u32, u64)]) {
    let subs: Vec<Value> = subs.iter().map(|&(id, ch)| json!({"id": id, "channelId": ch})).collect();
    ws.send(Message::text(json!({"op": "subscribe", "subscriptions": subs}).to_string())).unwrap();
}

/// Waits (bounded) until the server sees a subscription on each of `channels`.
fn wait_subscribed(server: &LiveServer, channels: &[usize]) {
    let t0 = Instant::now();
    while !channels.iter().all(|&c| server.subscribed(c)) {
        assert!(t0.elapsed() < Duration::from_secs(20), "the server never saw the subscriptions");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs `ticks` lockstep ticks recording into memory, the live view (if any) tapping the
/// recorder; returns the MCAP bytes.
fn record(p: &mut Program, ticks: u64, live: Option<&LiveServer>, opts: &RunOptions) -> Vec<u8> {
    let graph = p.spec.to_ron();
    let mut rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &graph).unwrap();
    if let Some(l) = live {
        rec.set_tap(Box::new(l.tap()));
    }
    p.run_lockstep(ticks, Some(&mut rec), opts).unwrap_or_else(|e| panic!("{e}"));
    rec.finish().unwrap().into_inner()
}

/// `(log time, payload)` of every message on `topic`.
fn recorded(mcap_bytes: &[u8], topic: &str) -> Vec<(u64, Vec<u8>)> {
    mcap::MessageStream::new(mcap_bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect()
}

#[test]
fn a_client_subscribes_to_two_channels_and_decodes_what_the_recording_holds() {
    let mut p = program("walk_in_place.ron", &[]);
    let tf = p.channels.iter().position(|c| c.topic == "/tf/transforms").expect("walk_in_place records /tf/transforms");
    let q = p.channels.iter().position(|c| c.topic == "/robot/q").expect("walk_in_place records /robot/q");
    let server = LiveServer::start(&p.channels, &local(0)).unwrap();
    let (mut ws, info, adv) = connect(server.addr(), p.channels.len());
    assert_eq!(info["name"], "gaitflow");
    // Read-only: no capability (no client publish, parameters, services).
    assert_eq!(info["capabilities"].as_array().map(|c| c.len()), Some(0), "{info}");
    // Same topics, schemas and encodings as the recording.
    for ch in &p.channels {
        let a = &adv[&ch.topic];
        assert_eq!(a["encoding"], "json");
        assert_eq!(a["schemaName"], ch.type_name.as_str());
        assert_eq!(a["schemaEncoding"], "jsonschema");
        let schema: Value = serde_json::from_str(a["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema, gaitflow_framework::port::message_schema(&ch.schema, ch.bare), "{}", ch.topic);
    }
    assert_eq!(adv["/tf/transforms"]["schemaName"], "foxglove.FrameTransforms");
    subscribe(&mut ws, &[(7, adv["/tf/transforms"]["id"].as_u64().unwrap()), (9, adv["/robot/q"]["id"].as_u64().unwrap())]);
    wait_subscribed(&server, &[tf, q]);

    // 0.3 s paced to real time, recording as `gaitflow run --live --record` does.
    let ticks = p.ticks_for(0.3);
    let bytes = record(&mut p, ticks, Some(&server), &RunOptions { pace: Some(1.0), ..Default::default() });
    let stats = server.finish();

    let mut got: BTreeMap<u32, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    loop {
        match ws.read() {
            Ok(Message::Binary(b)) => {
                assert_eq!(b[0], 0x01, "opcode of message data");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
                got.entry(sub).or_default().push((t, b[13..].to_vec()));
            }
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    let want_tf = recorded(&bytes, "/tf/transforms");
    let want_q = recorded(&bytes, "/robot/q");
    println!(
        "{} + {} messages recorded; live: {} offered, {} forwarded, {} dropped; received {} + {}",
        want_tf.len(),
        want_q.len(),
        stats.offered,
        stats.forwarded,
        stats.dropped,
        got.get(&7).map_or(0, |v| v.len()),
        got.get(&9).map_or(0, |v| v.len())
    );
    assert_eq!(stats.dropped, 0);
    assert_eq!(stats.offered, (want_tf.len() + want_q.len()) as u64, "only the two subscribed channels go to the server");
    assert_eq!(got.keys().copied().collect::<Vec<_>>(), vec![7, 9], "data only for the two subscriptions");
    // Every message, in order, at its logical time, byte for byte.
    assert!(got[&7] == want_tf, "the /tf/transforms messages differ from the recording's");
    assert!(got[&9] == want_q, "the /robot/q messages differ from the recording's");
    // And decoded: link poses with unit quaternions, in the world frame; joint angles.
    let (t, last) = got[&7].last().unwrap();
    let m: Value = serde_json::from_slice(last).unwrap();
    let tfs = m["transforms"].as_array().unwrap();
    assert!(tfs.len() > 10, "{} link transforms", tfs.len());
    assert!(tfs.iter().any(|x| x["parent_frame_id"] == "world"));
    for x in tfs {
        let r = &x["rotation"];
        let n: f64 = ["x", "y", "z", "w"].iter().map(|k| r[*k].as_f64().unwrap().powi(2)).sum();
        assert!((n - 1.0).abs() < 1e-6, "rotation of {} has norm² {n}", x["child_frame_id"]);
    }
    let stamp = &tfs[0]["timestamp"];
    assert_eq!(stamp["sec"].as_u64().unwrap() * 1_000_000_000 + stamp["nsec"].as_u64().unwrap(), *t, "stamp = log time");
    let qv: Value = serde_json::from_slice(&got[&9].last().unwrap().1).unwrap();
    let qv = qv["value"].as_array().unwrap();
    assert!(qv.len() >= 12 && qv.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)), "{qv:?}");
    assert!(qv.iter().any(|x| x.as_f64().unwrap().abs() > 1e-3), "the joints moved: {qv:?}");
}

#[test]
fn a_recording_made_with_the_live_view_is_byte_identical_to_one_without() {
    let ticks = 300;
    let plain = record(&mut program("walk_in_place.ron", &[]), ticks, None, &RunOptions::default());
    // With a client subscribed to every channel, lockstep and threaded.
    let mut p = program("walk_in_place.ron", &[]);
    let server = LiveServer::start(&p.channels, &local(0)).unwrap();
    let (mut ws, _, adv) = connect(server.addr(), p.channels.len());
    let subs: Vec<(u32, u64)> = adv.values().enumerate().map(|(i, c)| (i as u32, c["id"].as_u64().unwrap())).collect();
    subscribe(&mut ws, &subs);
    wait_subscribed(&server, &(0..p.channels.len()).collect::<Vec<_>>());
    let live = record(&mut p, ticks, Some(&server), &RunOptions::default());
    assert!(plain == live, "the lockstep recording changed with the live view");

    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut p = program("walk_in_place.ron", &[]);
    let graph = p.spec.to_ron();
    let mut rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &graph).unwrap();
    rec.set_tap(Box::new(server.tap()));
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    let (_, rec) = p.run_realtime(ticks, Some(rec), &RunOptions::default(), &rt).unwrap_or_else(|e| panic!("{e}"));
    let threaded = rec.unwrap().finish().unwrap().into_inner();
    let stats = server.finish();
    println!("live: {} offered, {} forwarded, {} dropped", stats.offered, stats.forwarded, stats.dropped);
    assert!(stats.forwarded > 0, "nothing reached the server");
    assert!(plain == threaded, "the threaded recording with the live view differs from the lockstep one without");
}

/// Wall time of each tick of an unpaced lockstep run (the control thread's step, the
/// recorder's encoding and the live tap included): p50, p99, p99.9, max in µs.
fn step_times(p: &mut Program, ticks: u64, live: Option<&LiveServer>) -> [f64; 4] {
    let times = Arc::new(Mutex::new(Vec::with_capacity(ticks as usize + 1)));
    let last = Arc::new(Mutex::new(Instant::now()));
    let (t2, l2) = (times.clone(), last.clone());
    let opts = RunOptions {
        progress: Some(Arc::new(move |_| {
            let now = Instant::now();
            let mut l = l2.lock().unwrap();
            t2.lock().unwrap().push(now.duration_since(*l).as_nanos() as u64);
            *l = now;
        })),
        progress_every: 1,
        ..Default::default()
    };
    *last.lock().unwrap() = Instant::now();
    record(p, ticks, live, &opts);
    let mut v = times.lock().unwrap().clone();
    v.sort_unstable();
    let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize] as f64 / 1e3;
    [q(0.5), q(0.99), q(0.999), *v.last().unwrap() as f64 / 1e3]
}

#[test]
fn a_stalled_client_does_not_hold_up_the_run() {
    let ticks = 3000;
    let fmt = |s: [f64; 4]| format!("p50 {:7.1} µs  p99 {:7.1} µs  p99.9 {:7.1} µs  max {:8.1} µs", s[0], s[1], s[2], s[3]);
    // Warm up (page faults, caches), then without live view.
    step_times(&mut program("walk_in_place.ron", &[]), 500, None);
    let base = step_times(&mut program("walk_in_place.ron", &[]), ticks, None);

    // A live view nobody watches.
    let mut p = program("walk_in_place.ron", &[]);
    let server = LiveServer::start(&p.channels, &local(0)).unwrap();
    let idle = step_times(&mut p, ticks, Some(&server));
    let idle_stats = server.finish();

    // A client that subscribes to every channel and then never reads: its socket buffers fill,
    // the server's queue for it overflows.
    let mut p = program("walk_in_place.ron", &[]);
    let opts = LiveOptions { client_backlog: 256, ..local(0) };
    let server = LiveServer::start(&p.channels, &opts).unwrap();
    let (mut ws, _, adv) = connect(server.addr(), p.channels.len());
    let subs: Vec<(u32, u64)> = adv.values().enumerate().map(|(i, c)| (i as u32, c["id"].as_u64().unwrap())).collect();
    subscribe(&mut ws, &subs);
    wait_subscribed(&server, &(0..p.channels.len()).collect::<Vec<_>>());
    let stalled = step_times(&mut p, ticks, Some(&server));
    let stalled_stats = server.finish();
    drop(ws);

    println!("walk_in_place.ron, {ticks} unpaced lockstep ticks, {} recorded channels, wall time per tick:", p.channels.len());
    println!("  no live view      {}", fmt(base));
    println!("  live, no client   {}  ({} messages offered)", fmt(idle), idle_stats.offered);
    println!(
        "  live, stalled     {}  ({} offered, {} forwarded, {} dropped at the queue to the server)",
        fmt(stalled),
        stalled_stats.offered,
        stalled_stats.forwarded,
        stalled_stats.dropped
    );
    assert_eq!(idle_stats.offered, 0, "no client, nothing handed over");
    assert_eq!(stalled_stats.offered, stalled_stats.forwarded + stalled_stats.dropped);
    assert!(stalled_stats.offered > 0);
}

#[test]
fn gaitflow_run_live_serves_and_reports_its_counters() {
    let exe = env!("CARGO_BIN_EXE_gaitflow");
    let dir = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new(exe)
        .args(["run", "graphs/demo_pid.ron", "--duration", "0.2", "--live", "127.0.0.1:0", "-q"])
        .current_dir(dir)
        .output()
        .unwrap();
    let (so, se) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{so}\n{se}");
    assert!(se.contains("live view: ws://127.0.0.1:"), "{se}");
    assert!(so.contains("live view: 0 messages for subscribed channels, 0 forwarded, 0 dropped"), "{so}");

    let bad = |args: &[&str], want: &str| {
        let out = std::process::Command::new(exe).args(args).current_dir(dir).output().unwrap();
        let se = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && se.contains(want), "{args:?}: {se}");
    };
    bad(&["run", "graphs/demo_pid.ron", "--live", "localhost"], "expected ADDR:PORT");
    bad(&["run", "graphs/demo_pid.ron", "--time-scale", "2"], "--time-scale paces a --realtime or a --live run");
    bad(&["run", "graphs/demo_pid.ron", "--live", "--time-scale=-1"], "--time-scale must be a positive number");
    bad(&["run", "graphs/demo_pid.ron", "--live-rate", "10"], "--live");
}

#[test]
fn with_a_client_watching_the_rate_group_threads_still_allocate_nothing_after_their_first_release() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut p = program("push_in_place_full.ron", &["duration_s=1.0"]);
    let ticks = p.default_ticks(1.0);
    let server = LiveServer::start(&p.channels, &local(0)).unwrap();
    let (mut ws, _, adv) = connect(server.addr(), p.channels.len());
    let subs: Vec<(u32, u64)> = adv.values().enumerate().map(|(i, c)| (i as u32, c["id"].as_u64().unwrap())).collect();
    subscribe(&mut ws, &subs);
    wait_subscribed(&server, &(0..p.channels.len()).collect::<Vec<_>>());
    // A client that keeps reading.
    let reader = std::thread::spawn(move || {
        let mut n = 0u64;
        while let Ok(m) = ws.read() {
            if m.is_binary() {
                n += 1;
            }
        }
        n
    });
    let graph = p.spec.to_ron();
    let mut rec = McapRecorder::new(std::io::Cursor::new(Vec::new()), &p.channels, p.base_rate_hz, &graph).unwrap();
    rec.set_tap(Box::new(server.tap()));
    let rt = RealTimeOptions { time_scale: None, ..Default::default() };
    ARMED.store(true, std::sync::atomic::Ordering::SeqCst);
    let r = p.run_realtime(ticks, Some(rec), &RunOptions::default(), &rt);
    ARMED.store(false, std::sync::atomic::Ordering::SeqCst);
    let (report, rec) = r.unwrap_or_else(|e| panic!("{e}"));
    rec.unwrap().finish().unwrap();
    let stats = server.finish();
    let received = reader.join().unwrap();
    let after = AFTER.load(std::sync::atomic::Ordering::SeqCst);
    println!(
        "{ticks} ticks free-running, {} channels: live {} offered, {} forwarded, {} dropped, {received} received; {after} allocations on rate-group threads after their first release",
        p.channels.len(),
        stats.offered,
        stats.forwarded,
        stats.dropped
    );
    assert!(report.groups.iter().all(|g| g.releases > 0), "{report}");
    assert!(stats.forwarded > 0 && received > 0, "nothing went live");
    assert_eq!(after, 0);
}
