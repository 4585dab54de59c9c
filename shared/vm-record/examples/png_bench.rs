//! Time to PNG one recorded frame, p50 over the frames of a recording
//! (`cargo run --release -p vm-record --example png_bench -- out/run.mcap`).
fn main() {
    let path = std::env::args().nth(1).expect("a recording");
    let rec = vm_record::Recording::open(std::path::Path::new(&path)).expect("readable");
    let pal = vm_record::palette();
    let frames: Vec<Vec<u8>> = rec
        .frames()
        .iter()
        .take(600)
        .map(|f| f.pixels().unwrap())
        .collect();
    let mut out = Vec::new();
    let mut t = Vec::new();
    let mut bytes = 0;
    for f in &frames {
        out.clear();
        let t0 = std::time::Instant::now();
        vm_record::frame_png(f, &pal, &mut out).unwrap();
        t.push(t0.elapsed().as_secs_f64() * 1e6);
        bytes += out.len();
    }
    t.sort_by(f64::total_cmp);
    println!(
        "{} frames: PNG p50 {:.0} µs, p99 {:.0} µs, {:.1} KB each",
        t.len(),
        t[t.len() / 2],
        t[t.len() * 99 / 100],
        bytes as f64 / t.len() as f64 / 1e3
    );
}
