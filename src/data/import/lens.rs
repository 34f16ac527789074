//! Lens models of a nerfstudio capture and the undistortion of its images onto a pinhole.
//!
//! The project's cameras are pinholes, so a distorted capture is resampled: each pixel of the
//! pinhole image takes the source pixel its ray hits through the lens (`UndistortMap`). Pixel
//! centres sit at +0.5 and image rows run downwards, as in OpenCV's and nerfstudio's
//! intrinsics; x = (u + 0.5 - cx) / fl_x, y = (v + 0.5 - cy) / fl_y.

use crate::base::Intrinsics;

/// A camera's lens as nerfstudio's `camera_model` and its coefficients give it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lens {
    Pinhole,
    /// OpenCV's radial (k1, k2, k3) and tangential (p1, p2) model.
    OpenCv {
        k: [f32; 3],
        p: [f32; 2],
    },
    /// OpenCV's equidistant fisheye model (k1..k4).
    Fisheye {
        k: [f32; 4],
    },
}

impl Lens {
    pub fn is_pinhole(&self) -> bool {
        match *self {
            Lens::Pinhole => true,
            Lens::OpenCv { k, p } => k == [0.0; 3] && p == [0.0; 2],
            Lens::Fisheye { .. } => false,
        }
    }

    /// Where the ray through normalised pinhole coordinates (x, y) lands on the distorted
    /// image, in normalised coordinates.
    pub fn distort(&self, x: f32, y: f32) -> (f32, f32) {
        match *self {
            Lens::Pinhole => (x, y),
            Lens::OpenCv { k, p } => {
                let r2 = x * x + y * y;
                let radial = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                (
                    x * radial + 2.0 * p[0] * x * y + p[1] * (r2 + 2.0 * x * x),
                    y * radial + p[0] * (r2 + 2.0 * y * y) + 2.0 * p[1] * x * y,
                )
            }
            Lens::Fisheye { k } => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-9 {
                    return (x, y);
                }
                let t = r.atan();
                let t2 = t * t;
                let td = t * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
                (x * td / r, y * td / r)
            }
        }
    }
}

/// For every pixel of the pinhole image, the source pixel coordinates (continuous, pixel
/// centres at +0.5) it samples, or `None` where its ray leaves the source image.
pub struct UndistortMap {
    pub pinhole: Intrinsics,
    pub source: Vec<Option<(f32, f32)>>,
}

impl UndistortMap {
    /// The map onto a pinhole of the source's size and centre whose focal lengths are scaled
    /// up (zoomed in, in 1% steps, to at most twice) until every pixel of it sees the source
    /// image, so no pixel of the result is unknown (an unknown mask pixel would read as
    /// background and carve the object away). `None` when no such scale exists.
    pub fn to_covered_pinhole(source: &Intrinsics, lens: &Lens) -> Option<Self> {
        (0..=100).find_map(|step| {
            let scale = 1.0 + 0.01 * step as f32;
            let pinhole = Intrinsics {
                fl_x: source.fl_x * scale,
                fl_y: source.fl_y * scale,
                ..*source
            };
            let map = Self::new(source, lens, pinhole);
            map.source.iter().all(Option::is_some).then_some(map)
        })
    }

    pub fn new(source: &Intrinsics, lens: &Lens, pinhole: Intrinsics) -> Self {
        let (w, h) = (source.w as f32, source.h as f32);
        let mut out = Vec::with_capacity((pinhole.w * pinhole.h) as usize);
        for v in 0..pinhole.h {
            for u in 0..pinhole.w {
                let x = (u as f32 + 0.5 - pinhole.cx) / pinhole.fl_x;
                let y = (v as f32 + 0.5 - pinhole.cy) / pinhole.fl_y;
                let (xd, yd) = lens.distort(x, y);
                let (su, sv) = (source.cx + xd * source.fl_x, source.cy + yd * source.fl_y);
                let inside = (0.0..w).contains(&su) && (0.0..h).contains(&sv);
                out.push(inside.then_some((su, sv)));
            }
        }
        Self {
            pinhole,
            source: out,
        }
    }

    /// Labels, normals or depth: the nearest source pixel (values are not blended).
    pub fn nearest<T: Copy>(&self, image: &[T], source_w: u32, outside: T) -> Vec<T> {
        self.source
            .iter()
            .map(|s| match s {
                Some((u, v)) => image[*v as usize * source_w as usize + *u as usize],
                None => outside,
            })
            .collect()
    }

    /// Colour: bilinear between the four source pixels around the sample.
    pub fn bilinear(&self, image: &[[u8; 3]], source_w: u32, source_h: u32) -> Vec<[u8; 3]> {
        let (w, h) = (source_w as i64, source_h as i64);
        let at = |x: i64, y: i64| image[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
        self.source
            .iter()
            .map(|s| {
                let Some((u, v)) = s else {
                    return [0; 3];
                };
                let (x, y) = (u - 0.5, v - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let corners = [
                    (at(x0, y0), (1.0 - fx) * (1.0 - fy)),
                    (at(x0 + 1, y0), fx * (1.0 - fy)),
                    (at(x0, y0 + 1), (1.0 - fx) * fy),
                    (at(x0 + 1, y0 + 1), fx * fy),
                ];
                std::array::from_fn(|c| {
                    let sum: f32 = corners.iter().map(|(p, w)| p[c] as f32 * w).sum();
                    sum.round().clamp(0.0, 255.0) as u8
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAMERA: Intrinsics = Intrinsics {
        fl_x: 50.0,
        fl_y: 50.0,
        cx: 32.0,
        cy: 24.0,
        w: 64,
        h: 48,
    };

    #[test]
    fn a_pinhole_maps_every_pixel_onto_itself() {
        let map = UndistortMap::to_covered_pinhole(&CAMERA, &Lens::Pinhole).unwrap();
        assert_eq!(map.pinhole, CAMERA);
        let labels: Vec<u16> = (0..64 * 48).collect();
        assert_eq!(map.nearest(&labels, 64, 0), labels);
    }

    #[test]
    fn a_distorted_straight_line_comes_out_straight() {
        // A vertical line x = 0.3 (normalised) drawn through the lens, then undistorted.
        for lens in [
            Lens::OpenCv {
                k: [0.2, 0.05, 0.0],
                p: [0.001, -0.002],
            },
            Lens::OpenCv {
                k: [-0.25, 0.0, 0.0],
                p: [0.0; 2],
            },
            Lens::Fisheye {
                k: [0.05, 0.01, 0.0, 0.0],
            },
        ] {
            let mut image = vec![0u16; 64 * 48];
            for i in 0..2000 {
                let y = -0.6 + 1.2 * i as f32 / 2000.0;
                let (xd, yd) = lens.distort(0.3, y);
                let (u, v) = (CAMERA.cx + xd * CAMERA.fl_x, CAMERA.cy + yd * CAMERA.fl_y);
                if (0.0..64.0).contains(&u) && (0.0..48.0).contains(&v) {
                    image[v as usize * 64 + u as usize] = 1;
                }
            }
            let map = UndistortMap::to_covered_pinhole(&CAMERA, &lens).unwrap();
            let out = map.nearest(&image, 64, 0);
            let p = map.pinhole;
            let expected_u = p.cx + 0.3 * p.fl_x;
            for v in 4..44 {
                let row = &out[v * 64..(v + 1) * 64];
                let on: Vec<usize> = (0..64).filter(|&u| row[u] == 1).collect();
                assert!(!on.is_empty(), "{lens:?}: row {v} lost the line");
                for u in on {
                    assert!(
                        (u as f32 + 0.5 - expected_u).abs() <= 1.5,
                        "{lens:?}: row {v}: pixel {u}, line at {expected_u}"
                    );
                }
            }
            assert!(map.source.iter().all(Option::is_some));
            if !lens.is_pinhole() {
                assert!(p.fl_x >= CAMERA.fl_x);
            }
        }
    }

    #[test]
    fn bilinear_colour_of_a_pinhole_is_the_image() {
        let image: Vec<[u8; 3]> = (0..64 * 48).map(|i| [(i % 251) as u8, 7, 200]).collect();
        let map = UndistortMap::new(&CAMERA, &Lens::Pinhole, CAMERA);
        assert_eq!(map.bilinear(&image, 64, 48), image);
    }
}
