//! Exact Euclidean distance transforms (Felzenszwalb & Huttenlocher's separable lower
//! envelope of parabolas) that also return the nearest site, and bilinear sampling of a
//! distance image with its gradient. The 2D Chamfer terms of identification read these.

/// Per pixel of a `w` x `h` image: the distance in pixels to the nearest site and that site's
/// pixel index (`u32::MAX` when there is no site at all).
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceImage {
    pub w: usize,
    pub h: usize,
    pub distance: Vec<f32>,
    pub nearest: Vec<u32>,
}

const FAR: f32 = 1e20;

/// 1D squared distance transform of `f` (sampled costs), with the arg-min of each output.
fn transform_1d(f: &[f32], out: &mut [f32], arg: &mut [usize]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0f32; n + 1];
    let mut k = 0usize;
    let first = f.iter().position(|&x| x < FAR);
    let Some(first) = first else {
        out.fill(FAR);
        arg.fill(usize::MAX);
        return;
    };
    v[0] = first;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    for q in first + 1..n {
        if f[q] >= FAR {
            continue;
        }
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f32) - (f[p] + (p * p) as f32)) / (2.0 * (q - p) as f32);
            // z[0] = -inf: never true for k = 0
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f32::INFINITY;
            break;
        }
    }
    let mut k = 0usize;
    for q in 0..n {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let p = v[k];
        let d = q as f32 - p as f32;
        out[q] = d * d + f[p];
        arg[q] = p;
    }
}

/// The distance transform of the sites (`true` pixels), row-major.
pub fn distance_transform(sites: &[bool], w: usize, h: usize) -> DistanceImage {
    assert_eq!(sites.len(), w * h, "site image size");
    // columns: squared vertical distance to the nearest site in the same column
    let mut col = vec![FAR; w * h];
    let mut col_arg = vec![usize::MAX; w * h];
    let (mut f, mut out, mut arg) = (vec![0.0; h], vec![0.0; h], vec![0usize; h]);
    for x in 0..w {
        for y in 0..h {
            f[y] = if sites[y * w + x] { 0.0 } else { FAR };
        }
        transform_1d(&f, &mut out, &mut arg);
        for y in 0..h {
            col[y * w + x] = out[y];
            col_arg[y * w + x] = arg[y];
        }
    }
    // rows over the column results
    let mut distance = vec![0.0; w * h];
    let mut nearest = vec![u32::MAX; w * h];
    let (mut f, mut out, mut arg) = (vec![0.0; w], vec![0.0; w], vec![0usize; w]);
    for y in 0..h {
        f.copy_from_slice(&col[y * w..(y + 1) * w]);
        transform_1d(&f, &mut out, &mut arg);
        for x in 0..w {
            let sx = arg[x];
            if sx == usize::MAX || out[x] >= FAR {
                distance[y * w + x] = FAR.sqrt();
                continue;
            }
            let sy = col_arg[y * w + sx];
            distance[y * w + x] = out[x].sqrt();
            nearest[y * w + x] = (sy * w + sx) as u32;
        }
    }
    DistanceImage {
        w,
        h,
        distance,
        nearest,
    }
}

impl DistanceImage {
    /// Bilinear distance at continuous pixel coordinates (pixel centres at +0.5), clamped to
    /// the image, and its gradient (d/du, d/dv). Outside the image the distance grows by the
    /// distance to the border, so points pushed out are pulled back in, except where the
    /// foreground reaches the border there (the distance at the border is below a pixel): an
    /// object cut by the image's edge goes on outside it, and its points must not be pulled in.
    pub fn sample(&self, u: f32, v: f32) -> (f32, [f32; 2]) {
        let (fx, fy) = (u - 0.5, v - 0.5);
        let (cx, cy) = (
            fx.clamp(0.0, (self.w - 1) as f32),
            fy.clamp(0.0, (self.h - 1) as f32),
        );
        let outside = ((fx - cx).powi(2) + (fy - cy).powi(2)).sqrt();
        let (x0, y0) = (
            (cx.floor() as usize).min(self.w.saturating_sub(2)),
            (cy.floor() as usize).min(self.h.saturating_sub(2)),
        );
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (tx, ty) = (cx - x0 as f32, cy - y0 as f32);
        let d = |x: usize, y: usize| self.distance[y * self.w + x];
        let (d00, d10, d01, d11) = (d(x0, y0), d(x1, y0), d(x0, y1), d(x1, y1));
        let value = d00 * (1.0 - tx) * (1.0 - ty)
            + d10 * tx * (1.0 - ty)
            + d01 * (1.0 - tx) * ty
            + d11 * tx * ty;
        // along an axis clamped at the border only the outside distance changes
        let mut grad = [
            if fx == cx {
                (d10 - d00) * (1.0 - ty) + (d11 - d01) * ty
            } else {
                0.0
            },
            if fy == cy {
                (d01 - d00) * (1.0 - tx) + (d11 - d10) * tx
            } else {
                0.0
            },
        ];
        if outside > 0.0 && value >= 1.0 {
            grad[0] += (fx - cx) / outside;
            grad[1] += (fy - cy) / outside;
            return (value + outside, grad);
        }
        (value, grad)
    }
}
