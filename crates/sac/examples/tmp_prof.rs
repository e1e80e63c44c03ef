use coadapt_nn::Matrix;
use coadapt_sac::{Batch, Sac, SacParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
fn main() {
    let threads: usize = std::env::args().nth(1).unwrap().parse().unwrap();
    let n: usize = std::env::args().nth(2).unwrap().parse().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut sac = Sac::new(&SacParams::default().check().unwrap(), 23, 6, &mut rng);
    let mut m = |cols: usize| Matrix::from_vec(256, cols, (0..256 * cols).map(|_| rng.random_range(-1.0..1.0)).collect());
    let batch = Batch { obs: m(23), actions: m(6), rewards: vec![0.5; 256], next_obs: m(23), terminals: vec![0.0; 256] };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut best = f64::MAX;
    let mut run = |sac: &mut Sac, rng: &mut ChaCha8Rng| {
        for _ in 0..n / 20 {
            let t = std::time::Instant::now();
            for _ in 0..20 { sac.update(&batch, rng); }
            best = best.min(t.elapsed().as_secs_f64() * 1e3 / 20.0);
        }
    };
    if threads == 0 {
        run(&mut sac, &mut rng);
    } else {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| run(&mut sac, &mut rng));
    }
    println!("threads {threads}: best {best:.2} ms/update ({:.0}/s)", 1e3 / best);
}
