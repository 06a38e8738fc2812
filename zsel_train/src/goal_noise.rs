//! Goal-embedding noise for imitation. The distilled label / sketch / audio / edgemap encoders
//! land near, not on, the image-goal embedding of matching views, and a policy trained only on
//! exact image-goal embeddings can grow sensitive to that error. Training it on perturbed goal
//! embeddings asks it to tolerate imprecise goals without showing it any target modality, so the
//! transfer stays zero-shot.

use rand::Rng;

/// Adds Gaussian noise to every `dim`-sized goal vector in `goals`, with a standard deviation per
/// component of `relative_std · ‖g‖ / √dim`, so the noise norm is about `relative_std · ‖g‖` and
/// the expected cosine to the clean vector about 1 / √(1 + relative_std²).
pub fn perturb_goals(goals: &mut [f32], dim: usize, relative_std: f32, rng: &mut impl Rng) {
    if relative_std <= 0.0 || dim == 0 {
        return;
    }
    for g in goals.chunks_exact_mut(dim) {
        let norm = g.iter().map(|v| v * v).sum::<f32>().sqrt();
        let sigma = relative_std * norm / (dim as f32).sqrt();
        for v in g.iter_mut() {
            *v += sigma * standard_normal(rng);
        }
    }
}

/// One N(0, 1) draw (Box–Muller; `rand` alone has no normal distribution).
fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln stays finite
    let u2: f64 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn cosine(a: &[f32], b: &[f32]) -> f32 {
        let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        let n = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        dot / (n(a) * n(b))
    }

    #[test]
    fn the_noise_gives_the_expected_cosine_and_zero_changes_nothing() {
        let dim = 128;
        let mut rng = StdRng::seed_from_u64(1);
        let clean: Vec<f32> = (0..dim * 64)
            .map(|i| ((i * 37 % 101) as f32) * 0.03 + 0.1)
            .collect();
        let mut noisy = clean.clone();
        perturb_goals(&mut noisy, dim, 0.0, &mut rng);
        assert_eq!(noisy, clean);
        perturb_goals(&mut noisy, dim, 0.5, &mut rng);
        let mean_cos: f32 = clean
            .chunks(dim)
            .zip(noisy.chunks(dim))
            .map(|(a, b)| cosine(a, b))
            .sum::<f32>()
            / 64.0;
        let want = 1.0 / (1.0f32 + 0.25).sqrt();
        assert!((mean_cos - want).abs() < 0.02, "{mean_cos} vs {want}");
        let mut again = clean.clone();
        perturb_goals(&mut again, dim, 0.5, &mut StdRng::seed_from_u64(1));
        let mut first = clean.clone();
        perturb_goals(&mut first, dim, 0.5, &mut StdRng::seed_from_u64(1));
        assert_eq!(again, first, "seeded: same noise");
    }
}
