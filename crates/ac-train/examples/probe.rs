//! Development probe: train with a config and print each cycle's protocol figures.
use ac_train::{TrainConfig, Trainer};
use f8_plant::protocol::run_from_alpha;
use f8_plant::EnvSpec;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let config = args.get(1).filter(|s| !s.is_empty()).map_or_else(TrainConfig::default, |p| TrainConfig::from_path(p.as_ref()).unwrap());
    let spec = args.get(2).map_or_else(EnvSpec::default, |p| EnvSpec::from_path(p.as_ref()).unwrap());
    let t0 = std::time::Instant::now();
    let mut trainer = Trainer::new(&spec, &config, std::env::var("AC_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0)).unwrap();
    println!("pretrain {:?} {:.1}s", trainer.training.pretrain, t0.elapsed().as_secs_f64());
    trainer.train(|t, r| {
        let p = t.policy();
        let js: Vec<String> = [25.69, 25.99, 27.0, 30.0, 35.0, 37.0]
            .iter()
            .map(|&a| {
                let m = run_from_alpha(&t.spec, &p, a);
                if m.recovered { format!("{:.4}", m.cost) } else { "  x   ".into() }
            })
            .collect();
        println!(
            "{:2} {:5.1}s a {:7.3} ({:6.3}) c {:6.4} ({:6.4}) rec {:.2} env {:?} J {}",
            r.cycle,
            t0.elapsed().as_secs_f64(),
            r.action_residual_deg,
            r.action_fit_deg,
            r.critic_residual,
            r.critic_fit,
            r.recoverable_fraction,
            r.envelope_deg,
            js.join(" ")
        );
    });
}
