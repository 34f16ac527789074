//! The kernel harness: a WGSL kernel and its CPU twin run on the same random inputs, and their
//! outputs must agree within a stated tolerance. GPU outputs are checked for poison first, so a
//! kernel that skips an element fails even when the CPU twin would have produced zero there.

use super::buffers::is_poison;
use crate::rng::Rng;

/// |gpu - cpu| <= abs + rel * |cpu| for every element.
#[derive(Debug, Clone, Copy)]
pub struct Tolerance {
    pub abs: f32,
    pub rel: f32,
}

/// How close two outputs came.
#[derive(Debug, Clone, Copy, Default)]
pub struct Agreement {
    pub elements: usize,
    pub max_abs_error: f32,
    pub max_rel_error: f32,
}

/// Compares one output of a kernel with its CPU twin; the error lists the first mismatches.
pub fn compare(what: &str, gpu: &[f32], cpu: &[f32], tol: Tolerance) -> Result<Agreement, String> {
    if gpu.len() != cpu.len() {
        return Err(format!(
            "{what}: GPU gave {} values, CPU twin {}",
            gpu.len(),
            cpu.len()
        ));
    }
    let mut report = Agreement {
        elements: gpu.len(),
        ..Default::default()
    };
    let mut bad = Vec::new();
    for (i, (&g, &c)) in gpu.iter().zip(cpu).enumerate() {
        if is_poison(g.to_bits()) {
            bad.push(format!("[{i}] never written by the kernel (poison)"));
        } else if !g.is_finite() || !c.is_finite() {
            if g.to_bits() != c.to_bits() {
                bad.push(format!("[{i}] gpu {g} cpu {c} (non-finite)"));
            }
        } else {
            let err = (g - c).abs();
            report.max_abs_error = report.max_abs_error.max(err);
            report.max_rel_error = report.max_rel_error.max(err / c.abs().max(1e-12));
            if err > tol.abs + tol.rel * c.abs() {
                bad.push(format!("[{i}] gpu {g} cpu {c} (|diff| {err:.3e})"));
            }
        }
    }
    if bad.is_empty() {
        Ok(report)
    } else {
        let shown: Vec<_> = bad.iter().take(8).cloned().collect();
        Err(format!(
            "{what}: {} of {} elements outside tolerance (abs {:e}, rel {:e}):\n  {}",
            bad.len(),
            gpu.len(),
            tol.abs,
            tol.rel,
            shown.join("\n  ")
        ))
    }
}

/// Like `compare` for integer outputs: must match exactly (after the poison check).
pub fn compare_exact(what: &str, gpu: &[u32], cpu: &[u32]) -> Result<(), String> {
    let poison = gpu.iter().position(|&x| is_poison(x));
    if let Some(i) = poison {
        return Err(format!(
            "{what}: [{i}] never written by the kernel (poison)"
        ));
    }
    let mismatch = gpu.iter().zip(cpu).position(|(g, c)| g != c);
    match (gpu.len() == cpu.len(), mismatch) {
        (true, None) => Ok(()),
        (false, _) => Err(format!(
            "{what}: GPU gave {} values, CPU twin {}",
            gpu.len(),
            cpu.len()
        )),
        (true, Some(i)) => Err(format!("{what}: [{i}] gpu {} cpu {}", gpu[i], cpu[i])),
    }
}

/// `n` uniform random values in [lo, hi).
pub fn random_vec(rng: &mut Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| rng.range(lo, hi)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::buffers::POISON;

    #[test]
    fn compare_catches_poison_mismatch_and_length() {
        let tol = Tolerance {
            abs: 1e-6,
            rel: 0.0,
        };
        assert!(compare("x", &[1.0, 2.0], &[1.0, 2.0], tol).is_ok());
        assert!(compare("x", &[1.0, 2.1], &[1.0, 2.0], tol).is_err());
        assert!(compare("x", &[1.0], &[1.0, 2.0], tol).is_err());
        let err = compare("x", &[f32::from_bits(POISON)], &[0.0], tol).unwrap_err();
        assert!(err.contains("poison"), "{err}");
        assert!(compare("x", &[f32::NAN], &[0.0], tol).is_err());
        assert!(compare_exact("n", &[POISON], &[POISON]).is_err());
        assert!(compare_exact("n", &[3, 4], &[3, 4]).is_ok());
        assert!(compare_exact("n", &[3, 5], &[3, 4]).is_err());
    }
}
