//! The live view's hand-over cost on the thread that runs the recorder: a 1 kHz graph
//! recording 50 channels, 100 ticks per iteration, with the live view's tap on the recorder
//! and a client subscribed to every channel, against the same run without the tap, in the
//! same run:
//!
//! - `lockstep/tap_off`: recorded, no live view (the baseline);
//! - `lockstep/tap_stalled`: the server side stalled ([`LiveServer::hold`]) so the queue to it
//!   is full and every message takes the drop path (what a run sees while the live view is
//!   behind: the "slow clients never slow a control thread" claim);
//! - `lockstep/tap_forwarding`: the server draining: a message is copied into a preallocated
//!   buffer and queued while one is free, dropped otherwise (its client never reads; the SDK
//!   drops its oldest); the printed counters say how many took which path;
//! - `free_run/tap_off` and `free_run/tap_stalled`: the same graph split into two rate
//!   groups, threaded and free-running, where the tap runs on the recorder thread and the
//!   rate-group threads never touch it.
//!
//! In a lockstep run the recorder is the stepping thread, so there the tap's cost is a
//! control thread's cost; in a real-time run it is the recorder thread's. Prints the per-tick
//! cost of each and the ratios to the baseline.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow::live::{LiveOptions, LiveServer};
use gaitflow_framework::{McapRecorder, Program, RealTimeOptions, RunOptions};
use serde_json::{Value, json};
use std::io::Cursor;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::{ClientRequestBuilder, Message, WebSocket};

const TICKS: u64 = 100;

fn graph(two_groups: bool) -> String {
    let blocks: Vec<String> = (0..50)
        .map(|i| {
            let rate = if two_groups && i % 2 == 1 { "b" } else { "a" };
            format!(r#"(name: "s{i}", kind: "Sine", rate: "{rate}", params: (amplitude: 1.0, frequency_hz: {}.0))"#, i + 1)
        })
        .collect();
    let rates = if two_groups { r#"{ "a": 1000, "b": 500 }"# } else { r#"{ "a": 1000 }"# };
    format!(r#"(rates: {rates}, blocks: [{}], record: All)"#, blocks.join(",\n"))
}

/// A WebSocket client subscribed to every channel that never reads.
fn subscribed_client(server: &LiveServer, n: usize) -> WebSocket<TcpStream> {
    let addr = server.addr();
    let stream = TcpStream::connect(addr).expect("connect");
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    let req = ClientRequestBuilder::new(format!("ws://{addr}").parse().expect("url")).with_sub_protocol("foxglove.sdk.v1");
    let (mut ws, _) = tungstenite::client(req, stream).expect("handshake");
    let mut ids = Vec::new();
    while ids.len() < n {
        if let Message::Text(t) = ws.read().expect("advertisements") {
            let v: Value = serde_json::from_str(t.as_str()).expect("json");
            if v["op"] == "advertise" {
                ids.extend(v["channels"].as_array().expect("channels").iter().map(|c| c["id"].as_u64().expect("id")));
            }
        }
    }
    let subs: Vec<Value> = ids.iter().enumerate().map(|(i, &c)| json!({"id": i, "channelId": c})).collect();
    ws.send(Message::text(json!({"op": "subscribe", "subscriptions": subs}).to_string())).expect("subscribe");
    let t0 = Instant::now();
    while !(0..n).all(|c| server.subscribed(c)) {
        assert!(t0.elapsed() < Duration::from_secs(20), "the server never saw the subscriptions");
        std::thread::sleep(Duration::from_millis(5));
    }
    ws
}

fn recorder(p: &Program, tap: Option<&LiveServer>) -> McapRecorder<Cursor<Vec<u8>>> {
    let mut rec =
        McapRecorder::new(Cursor::new(Vec::with_capacity(1 << 22)), &p.channels, p.base_rate_hz, &p.spec.to_ron()).expect("recorder");
    if let Some(s) = tap {
        rec.set_tap(Box::new(s.tap()));
    }
    rec
}

fn bench(c: &mut Criterion) {
    let opts = RunOptions::default();
    let live_opts = LiveOptions { addr: "127.0.0.1:0".parse().expect("addr"), queue: 1024, ..LiveOptions::default() };
    let mut g = c.benchmark_group("live_handover");
    g.sample_size(30).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));

    // Lockstep: the tap runs on the stepping thread.
    let mut p = util::program(&graph(false));
    let n = p.channels.len();
    let mut rec = recorder(&p, None);
    g.bench_function("lockstep/tap_off", |b| {
        b.iter_custom(|i| util::timed("ls_off", i, || drop(p.run_lockstep(TICKS, Some(&mut rec), &opts).expect("run"))))
    });
    drop(rec);

    let server = LiveServer::start(&p.channels, &live_opts).expect("live view");
    let ws = subscribed_client(&server, n);
    server.hold(true);
    let mut rec = recorder(&p, Some(&server));
    g.bench_function("lockstep/tap_stalled", |b| {
        b.iter_custom(|i| util::timed("ls_stalled", i, || drop(p.run_lockstep(TICKS, Some(&mut rec), &opts).expect("run"))))
    });
    let stalled = server.stats();
    server.hold(false);
    drop(rec);
    let mut rec = recorder(&p, Some(&server));
    g.bench_function("lockstep/tap_forwarding", |b| {
        b.iter_custom(|i| util::timed("ls_fwd", i, || drop(p.run_lockstep(TICKS, Some(&mut rec), &opts).expect("run"))))
    });
    drop(rec);
    drop(ws);
    let all = server.finish();

    // Threaded free runs: the tap runs on the recorder thread.
    let rt = RealTimeOptions { time_scale: None, ..RealTimeOptions::default() };
    let mut q = util::program(&graph(true));
    g.bench_function("free_run/tap_off", |b| b.iter_custom(|i| util::timed_each("fr_off", i, || free_run(&mut q, None, &opts, &rt))));
    let server = LiveServer::start(&q.channels, &live_opts).expect("live view");
    let ws = subscribed_client(&server, q.channels.len());
    server.hold(true);
    g.bench_function("free_run/tap_stalled", |b| {
        b.iter_custom(|i| util::timed_each("fr_stalled", i, || free_run(&mut q, Some(&server), &opts, &rt)))
    });
    let fr_stats = server.stats();
    drop(ws);
    server.finish();
    g.finish();

    let per_tick = |name: &str| util::mean_ns(name) / TICKS as f64;
    let (off, st, fwd) = (per_tick("ls_off"), per_tick("ls_stalled"), per_tick("ls_fwd"));
    let msgs = n as f64; // recorded messages per tick
    println!("live view hand-over, {n} channels recorded at 1 kHz, a client subscribed to all, per tick:");
    let (fwd_offered, fwd_forwarded) = (all.offered - stalled.offered, all.forwarded - stalled.forwarded);
    println!(
        "  lockstep: tap off {off:.0} ns; stalled (drop path) {st:.0} ns = {:.3}x ({:+.1} ns per message); server draining {fwd:.0} ns = {:.3}x ({:+.1} ns per message)",
        st / off,
        (st - off) / msgs,
        fwd / off,
        (fwd - off) / msgs
    );
    println!(
        "  stalled: {} messages offered, {} forwarded, {} dropped; server draining: {fwd_offered} offered, {fwd_forwarded} copied and forwarded, the rest dropped (the server thread keeps up with {:.1} % of them)",
        stalled.offered,
        stalled.forwarded,
        stalled.dropped,
        100.0 * fwd_forwarded as f64 / fwd_offered.max(1) as f64
    );
    let (fr_off, fr_st) = (per_tick("fr_off"), per_tick("fr_stalled"));
    println!(
        "  threaded free run (two rate groups, the tap on the recorder thread): tap off {fr_off:.0} ns; stalled {fr_st:.0} ns = {:.3}x; {} dropped",
        fr_st / fr_off,
        fr_stats.dropped
    );
    assert!(stalled.dropped > 0 && stalled.forwarded <= 1024 + stalled.offered / 100, "the stalled runs took the drop path: {stalled:?}");
}

/// One threaded free run of `TICKS` ticks, recorded (the recorder's setup and finish
/// outside the timed part); returns the run's wall time.
fn free_run(q: &mut Program, tap: Option<&LiveServer>, opts: &RunOptions, rt: &RealTimeOptions) -> Duration {
    let rec = recorder(q, tap);
    let t0 = Instant::now();
    let (_, rec) = q.run_realtime(TICKS, Some(rec), opts, rt).expect("run");
    let d = t0.elapsed();
    drop(rec);
    d
}

criterion_group! {
    name = benches;
    // No plots: criterion's PDF plots need a system font this machine kind lacks.
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
