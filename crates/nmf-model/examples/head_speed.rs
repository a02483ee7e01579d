use nmf_core::Object;
use nmf_model::{ModelConfig, ValueField};
use std::time::Instant;

fn main() {
    let object = Object::builtin("box_a").unwrap();
    let poses: Vec<[f32; 9]> = (0..1280)
        .map(|i| {
            let x = (i as f32 * 0.37).sin() * 0.2;
            [x, 0.1, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        })
        .collect();
    for (layers, hidden) in [
        (20, 256),
        (10, 256),
        (8, 256),
        (6, 256),
        (20, 128),
        (10, 128),
        (8, 128),
        (8, 192),
        (6, 128),
    ] {
        let cfg = ModelConfig {
            layers,
            hidden,
            ..ModelConfig::default()
        };
        let field = ValueField::untrained(&cfg, 0);
        let e = field.embed_object(&object, 0).unwrap();
        let mut t = Vec::new();
        for _ in 0..40 {
            let s = Instant::now();
            std::hint::black_box(e.query(&poses));
            t.push(s.elapsed().as_secs_f64());
        }
        t.sort_by(f64::total_cmp);
        println!(
            "{layers} x {hidden}: 1280 poses median {:.2} ms",
            1e3 * t[t.len() / 2]
        );
    }
}
