//! GP fit and q-point proposal timings on Hartmann-6 data (seeded), the sizes the issue
//! names: a cold fit on 400 points in 6-D, and one q = 4 ask from 380 points.

use criterion::{Criterion, criterion_group, criterion_main};
use egodrive_study::design::{MaximinLatinHypercube, SamplingMethod};
use egodrive_study::engine::{Direction, Optimizer, OptimizerSettings};
use egodrive_study::gp::{GaussianProcess, GpConfig};
use egodrive_study::synthetic::SyntheticFunction;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn data(n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let f = SyntheticFunction::Hartmann6;
    let x = MaximinLatinHypercube { swaps: 2000, ..Default::default() }.sample(n, 6, &mut ChaCha8Rng::seed_from_u64(0));
    let y = x.iter().map(|p| f.eval(p).expect("6-D")).collect();
    (x, y)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("gp");
    g.sample_size(10);
    let (x, y) = data(400);
    g.bench_function("fit_cold/n=400/d=6", |b| {
        b.iter(|| GaussianProcess::fit(black_box(&x), black_box(&y), &GpConfig::default(), None).expect("fits"))
    });
    let (x, y) = data(380);
    let space = SyntheticFunction::Hartmann6.space().check().expect("valid");
    let mut opt = Optimizer::new(space, OptimizerSettings::default().check().expect("valid"), Direction::Minimize);
    for (u, v) in x.iter().zip(&y) {
        opt.tell(u.clone(), *v).expect("in the cube");
    }
    opt.fit(1).expect("fits");
    g.bench_function("ask/n=380/q=4/portfolio-kb", |b| {
        b.iter(|| {
            // Each iteration starts from the same warm start, as the study's next ask would.
            let mut o = opt.clone();
            o.ask(4, &[], black_box(2)).expect("proposes")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
