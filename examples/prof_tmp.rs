fn main() {
    let t = eoshape::Target::from_image_path(std::path::Path::new("targets/step-channel.png"), false).unwrap();
    let s = eoshape::DesignSettings::default();
    if std::env::var("SEQ").is_ok() { faer::set_global_parallelism(faer::Par::Seq); }
    let mut v = vec![[0.0f64; 5]; 0];
    for _ in 0..100 { let r = eoshape::design(&t, &s).unwrap().report.timings_ms; v.push([r.target, r.gram, r.solve, r.evaluate, r.total]); }
    for k in 0..5 { let mut c: Vec<f64> = v.iter().map(|x| x[k]).collect(); c.sort_by(|a,b| a.total_cmp(b)); print!("{:.2} ", c[50]); }
    println!();
}
