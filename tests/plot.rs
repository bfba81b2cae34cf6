//! `gaitflow plot` end to end on a short recording of the main job: SVG and PNG figures (the
//! PNG with its text, drawn with the bundled font), field paths into vectors and structs, the
//! time window, and located errors for an unknown topic, an unknown field, a non-numeric
//! field, a bad extension and an empty window.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn gaitflow(args: &[&str]) -> (bool, String, String) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_gaitflow")).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().expect("run gaitflow");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// 0.4 s of the main job, recorded once for all tests (the folder lives as long as the process).
fn recording() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("push.mcap");
        let (ok, _, err) = gaitflow(&["run", "graphs/push_in_place.ron", "--duration", "0.4", "-q", "--record", rec.to_str().unwrap()]);
        assert!(ok, "{err}");
        (dir, rec)
    })
    .1
}

fn out(name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(name);
    (d, p)
}

/// Decodes an 8-bit RGB or RGBA PNG: (width, height, RGB bytes).
fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf[..info.buffer_size()].to_vec(),
        png::ColorType::Rgba => buf[..info.buffer_size()].chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        c => panic!("unexpected PNG colour type {c:?}"),
    };
    (info.width, info.height, rgb)
}

#[test]
fn plots_vector_elements_and_struct_fields_to_svg() {
    let rec = recording().to_str().unwrap();
    let (_d, svg) = out("cog.svg");
    let (ok, stdout, err) = gaitflow(&[
        "plot",
        rec,
        "/robot/true_cog_m:2",
        "/robot/true_inclination_rad",
        "/fsm/state:step.cog_height_m",
        "-o",
        svg.to_str().unwrap(),
        "--title",
        "CoG height and inclination",
    ]);
    assert!(ok, "{err}");
    // The vector expands to its two elements: 1 + 2 + 1 series.
    assert!(stdout.contains("4 series") && stdout.contains("t = 0.000 .. 0.399 s"), "{stdout}");
    let text = std::fs::read_to_string(&svg).unwrap();
    for want in [
        ">\nCoG height and inclination\n<",
        ">\nt [s]\n<",
        "/robot/true_cog_m:2",
        "/robot/true_inclination_rad:0",
        "/robot/true_inclination_rad:1",
        "/fsm/state:step.cog_height_m",
    ] {
        assert!(text.contains(want), "the SVG has no {want:?}");
    }
    // One polyline per series (plus the legend's four sample lines).
    assert!(text.matches("<polyline").count() >= 4, "{}", text.matches("<polyline").count());
}

#[test]
fn a_png_has_its_text_and_the_window_cuts_the_time() {
    let rec = recording().to_str().unwrap();
    let (_d, png) = out("fig.png");
    let (ok, stdout, err) =
        gaitflow(&["plot", rec, "/robot/true_cog_m:0", "-o", png.to_str().unwrap(), "--t0", "0.1", "--t1", "0.25", "--size", "800x500"]);
    assert!(ok, "{err}");
    assert!(stdout.contains("1 series, 151 points, t = 0.100 .. 0.250 s"), "{stdout}");
    let (w, h, rgb) = decode_png(&png);
    assert_eq!((w, h), (800, 500));
    let dark =
        |y0: u32, y1: u32| rgb[(y0 * w * 3) as usize..(y1 * w * 3) as usize].chunks(3).filter(|p| p.iter().all(|c| *c < 128)).count();
    // The title (`push.mcap, t = 0.100 .. 0.250 s`) in rows 22..46: without a font there would
    // be only the frame's two sides there (a text-less chart starts its frame at the margin).
    let title = dark(22, 46);
    assert!(title > 200, "only {title} dark pixels where the title is: the PNG has no text");
    // The x-axis label `t [s]` and the tick labels below the plot area.
    let bottom = dark(h - 45, h - 20);
    assert!(bottom > 100, "only {bottom} dark pixels under the x axis");
}

#[test]
fn unknown_topics_and_fields_are_errors_that_list_what_there_is() {
    let rec = recording().to_str().unwrap();
    let (_d, svg) = out("x.svg");
    let o = svg.to_str().unwrap();
    let (ok, _, err) = gaitflow(&["plot", rec, "/robot/true_cog", "-o", o]);
    assert!(!ok && err.contains("no channel `/robot/true_cog`; did you mean \"/robot/true_cog_m\"?"), "{err}");
    assert!(err.contains("channels: ") && err.contains("/fsm/state") && err.contains("/ik/q_d"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", rec, "/robot/true_cog_m:3", "-o", o]);
    assert!(!ok && err.contains("channel `/robot/true_cog_m` has no field `3`") && err.contains("numeric fields: 0, 1, 2"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", rec, "/fsm/state:step.lenght_x_m", "-o", o]);
    assert!(!ok && err.contains("has no field `step.lenght_x_m`") && err.contains("step.length_x_m"), "{err}");
    // A text is not a number; the message lists the fields that are.
    let (ok, _, err) = gaitflow(&["plot", rec, "/fsm/state:phase", "-o", o]);
    assert!(!ok && err.contains("`/fsm/state:phase` is not a number (it is the text \"Standing\")"), "{err}");
    assert!(err.contains("step.cog_height_m"), "{err}");
    assert!(!svg.exists(), "a failed plot wrote {o}");
}

#[test]
fn bad_outputs_windows_and_recordings_are_errors() {
    let rec = recording().to_str().unwrap();
    let (d, pdf) = out("fig.pdf");
    let (ok, _, err) = gaitflow(&["plot", rec, "/robot/true_cog_m:2", "-o", pdf.to_str().unwrap()]);
    assert!(!ok && err.contains("cannot write a `.pdf` figure") && err.contains(".svg or .png"), "{err}");
    let svg = d.path().join("w.svg");
    let svg = svg.to_str().unwrap();
    let (ok, _, err) = gaitflow(&["plot", rec, "/robot/true_cog_m:2", "-o", svg, "--t0", "5", "--t1", "6"]);
    assert!(!ok && err.contains("no numbers in the window 5..6 s (it was recorded from 0.000 to 0.399 s)"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", rec, "/robot/true_cog_m:2", "-o", svg, "--t0", "0.3", "--t1", "0.2"]);
    assert!(!ok && err.contains("--t0 0.3 is not before --t1 0.2"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", rec, "/ik/q_d", "/robot/q", "-o", svg]);
    assert!(!ok && err.contains("selects 24 numbers, more than the 24 series"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", "no/such.mcap", "/a", "-o", svg]);
    assert!(!ok && err.contains("cannot read recording no/such.mcap"), "{err}");
    let (ok, _, err) = gaitflow(&["plot", "graphs/demo_pid.ron", "/a", "-o", svg]);
    assert!(!ok && err.contains("graphs/demo_pid.ron: corrupt MCAP message: Bad magic number"), "{err}");
}
