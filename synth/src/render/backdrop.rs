//! Real photos behind rendered faces: each annotated photo is placed by the similarity that takes
//! its 68 landmarks onto the rendered face's, so its hair, ears, neck, clothes and background
//! surround the synthetic head where a real face's would (issue 15, photographic backgrounds).
//! The rendered head covers the photo's own face; of a few random photos (and their mirror
//! images) the one whose aligned landmarks lie closest is taken, so the photo's jaw and hair
//! line stay near the synthetic ones.

use super::Canvas;
use facecap::io::{load_rgb, Dataset};
use facecap::{Error, Result, Shape, Similarity2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Arc;

/// Where a shot's backdrop photo goes: the photo (file stem in its folder), whether it is
/// mirrored first, and the similarity from (mirrored) photo pixels to image pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhotoPlacement {
    pub photo: String,
    pub mirrored: bool,
    pub photo_to_image: Similarity2,
    /// Root-mean-square distance of the aligned photo landmarks from the rendered ones, in
    /// image pixels.
    pub landmark_rms: f32,
}

struct BackdropPhoto {
    stem: String,
    image: image::RgbImage,
    landmarks: Shape,
    /// The landmarks of the mirror image (`x -> width - 1 - x`, renumbered by the scheme's
    /// mirror).
    mirrored: Shape,
}

/// A set of annotated photos to place behind rendered faces.
pub struct PhotoBackdrops {
    photos: Vec<BackdropPhoto>,
    by_stem: HashMap<String, usize>,
    /// Share of shots that get a photo (the rest keep the procedural background).
    pub probability: f32,
    /// Photos tried per shot; the best-aligned one is used.
    pub candidates: usize,
}

impl std::fmt::Debug for PhotoBackdrops {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhotoBackdrops")
            .field("photos", &self.photos.len())
            .field("probability", &self.probability)
            .field("candidates", &self.candidates)
            .finish()
    }
}

/// The backdrops a sampler may use: none (the procedural background only) or a shared set.
/// Two values are equal when they are both empty or share one set.
#[derive(Clone, Debug, Default)]
pub struct Backdrops(pub Option<Arc<PhotoBackdrops>>);

impl PartialEq for Backdrops {
    fn eq(&self, other: &Self) -> bool {
        match (&self.0, &other.0) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

impl Backdrops {
    pub fn get(&self) -> Option<&PhotoBackdrops> {
        self.0.as_deref()
    }
}

const PLACEMENT_STREAM: u64 = 0x6A09_E667_F3BC_C909;

impl PhotoBackdrops {
    /// Reads the photos of `dataset` at `indices` (its landmarks must be 68 iBUG points).
    pub fn load(dataset: &Dataset, indices: &[usize], probability: f32, candidates: usize) -> Result<Self> {
        if dataset.n_points() != 68 {
            return Err(Error::Dataset {
                path: dataset.root.clone(),
                msg: format!(
                    "background photos need 68-point annotations, this folder has {}",
                    dataset.n_points()
                ),
            });
        }
        if indices.is_empty() {
            return Err(Error::Dataset {
                path: dataset.root.clone(),
                msg: "no photos selected for backgrounds".into(),
            });
        }
        let photos = indices
            .par_iter()
            .map(|&i| {
                let s = &dataset.samples[i];
                Ok((s.key.clone(), load_rgb(&s.image_path)?, s.shape.clone()))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self::from_photos(
            photos,
            &dataset.scheme.mirror,
            probability,
            candidates,
        ))
    }

    /// A set from photos already in memory: `(name, image, 68 landmarks)`; `mirror` renumbers
    /// the landmarks of a mirror image (`LandmarkScheme::mirror`).
    pub fn from_photos(
        photos: Vec<(String, image::RgbImage, Shape)>,
        mirror: &[usize],
        probability: f32,
        candidates: usize,
    ) -> Self {
        let photos: Vec<BackdropPhoto> = photos
            .into_iter()
            .map(|(stem, image, landmarks)| {
                let w = image.width() as f32;
                let mut mirrored = landmarks.clone();
                for k in 0..landmarks.len() {
                    let p = landmarks.point(k);
                    mirrored.set_point(mirror.get(k).copied().unwrap_or(k), [w - 1.0 - p[0], p[1]]);
                }
                BackdropPhoto {
                    stem,
                    image,
                    landmarks,
                    mirrored,
                }
            })
            .collect();
        let by_stem = photos
            .iter()
            .enumerate()
            .map(|(k, p)| (p.stem.clone(), k))
            .collect();
        PhotoBackdrops {
            photos,
            by_stem,
            probability,
            candidates: candidates.max(1),
        }
    }

    pub fn len(&self) -> usize {
        self.photos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.photos.is_empty()
    }

    /// The placement for a shot whose rendered landmarks are `landmarks`, drawn from
    /// `seed` (a stream of its own, so the shot's other draws do not change); `None` when the
    /// shot keeps its procedural background or its landmarks are not all in front of the camera.
    pub fn place(&self, seed: u64, landmarks: &Shape) -> Option<PhotoPlacement> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ PLACEMENT_STREAM);
        if self.photos.is_empty()
            || !rng.gen_bool(self.probability.clamp(0.0, 1.0) as f64)
            || !landmarks.is_finite()
        {
            return None;
        }
        let mut best: Option<(f32, PhotoPlacement)> = None;
        for _ in 0..self.candidates {
            let k = rng.gen_range(0..self.photos.len());
            let mirrored = rng.gen_bool(0.5);
            let photo = &self.photos[k];
            let from = if mirrored {
                &photo.mirrored
            } else {
                &photo.landmarks
            };
            if from.len() != landmarks.len() {
                continue;
            }
            let t = Similarity2::fit(from, landmarks);
            let sq: f32 = from
                .points()
                .zip(landmarks.points())
                .map(|(p, q)| {
                    let m = t.apply(p);
                    (m[0] - q[0]).powi(2) + (m[1] - q[1]).powi(2)
                })
                .sum();
            let rms = (sq / landmarks.len().max(1) as f32).sqrt();
            if best.as_ref().is_none_or(|(b, _)| rms < *b) {
                best = Some((
                    rms,
                    PhotoPlacement {
                        photo: photo.stem.clone(),
                        mirrored,
                        photo_to_image: t,
                        landmark_rms: rms,
                    },
                ));
            }
        }
        best.map(|(_, p)| p)
    }

    /// Draws the placed photo over `canvas` (linear RGB: the photo's 8-bit values are taken as
    /// display-gamma 2.2, the inverse of `Canvas::to_rgb8`), bilinearly; pixels that map outside
    /// the photo keep what the canvas holds.
    pub fn paint(&self, placement: &PhotoPlacement, canvas: &mut Canvas) -> Result<()> {
        let photo = self
            .by_stem
            .get(&placement.photo)
            .map(|&k| &self.photos[k])
            .ok_or_else(|| {
                Error::invalid(
                    "background_photo",
                    &placement.photo,
                    format!("not among the {} loaded background photos", self.photos.len()),
                )
            })?;
        let lut = super::linear_from_8bit();
        let img = &photo.image;
        let (pw, ph) = (img.width() as usize, img.height() as usize);
        let raw = img.as_raw();
        let inv = placement.photo_to_image.inverse();
        let mirrored = placement.mirrored;
        let width = canvas.width;
        canvas
            .data
            .par_chunks_mut(width)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, out) in row.iter_mut().enumerate() {
                    let q = inv.apply([x as f32, y as f32]);
                    let qx = if mirrored { pw as f32 - 1.0 - q[0] } else { q[0] };
                    let qy = q[1];
                    if !(qx >= 0.0 && qy >= 0.0 && qx <= (pw - 1) as f32 && qy <= (ph - 1) as f32) {
                        continue;
                    }
                    let (x0, y0) = (qx as usize, qy as usize);
                    let (x1, y1) = ((x0 + 1).min(pw - 1), (y0 + 1).min(ph - 1));
                    let (fx, fy) = (qx - x0 as f32, qy - y0 as f32);
                    let at = |xx: usize, yy: usize, c: usize| lut[raw[(yy * pw + xx) * 3 + c] as usize];
                    *out = [0, 1, 2].map(|c| {
                        (1.0 - fy) * ((1.0 - fx) * at(x0, y0, c) + fx * at(x1, y0, c))
                            + fy * ((1.0 - fx) * at(x0, y1, c) + fx * at(x1, y1, c))
                    });
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use facecap::scheme::LandmarkScheme;

    /// A 68-point shape: a grid of points over `[20, 60] x [30, 70]`, asymmetric enough that a
    /// similarity is pinned down.
    fn grid_shape() -> Shape {
        let pts: Vec<[f32; 2]> = (0..68)
            .map(|i| {
                [
                    20.0 + (i % 9) as f32 * 5.0,
                    30.0 + (i / 9) as f32 * 5.0 + 0.1 * (i % 3) as f32,
                ]
            })
            .collect();
        Shape::from_points(&pts)
    }

    fn gradient(w: u32, h: u32) -> image::RgbImage {
        image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 2) as u8, (y * 2) as u8, 90]))
    }

    fn set(probability: f32, candidates: usize) -> PhotoBackdrops {
        PhotoBackdrops::from_photos(
            vec![("a".into(), gradient(100, 110), grid_shape())],
            &LandmarkScheme::ibug68().mirror,
            probability,
            candidates,
        )
    }

    #[test]
    fn placement_recovers_the_similarity_between_photo_and_face_landmarks() {
        let truth = Similarity2::from_parts(1.7, 0.2, 31.0, -4.0);
        let face = grid_shape().transformed(&truth);
        let b = set(1.0, 16);
        let placed: Vec<PhotoPlacement> = (0..20).filter_map(|s| b.place(s, &face)).collect();
        assert_eq!(placed.len(), 20, "probability 1 places every shot");
        // With 16 tries the unmirrored photo is drawn at least once (1 - 2^-16), and it fits
        // exactly while the mirror image cannot.
        for p in &placed {
            assert!(!p.mirrored, "{p:?}");
            assert!(p.landmark_rms < 1e-3, "{p:?}");
            let t = p.photo_to_image;
            for (u, v) in [(t.a, truth.a), (t.b, truth.b), (t.tx, truth.tx), (t.ty, truth.ty)] {
                assert!((u - v).abs() < 1e-3, "{t:?} against {truth:?}");
            }
        }
        assert_eq!(b.place(5, &face), b.place(5, &face), "a function of the seed");
    }

    #[test]
    fn probability_zero_and_unprojectable_landmarks_keep_the_procedural_background() {
        let face = grid_shape();
        assert!((0..50).all(|s| set(0.0, 4).place(s, &face).is_none()));
        let mut bad = face.clone();
        bad.set_point(3, [f32::NAN, 1.0]);
        assert!(set(1.0, 4).place(1, &bad).is_none());
        let some = (0..400)
            .filter(|&s| set(0.25, 1).place(s, &face).is_some())
            .count();
        assert!((60..140).contains(&some), "{some} of 400 at probability 0.25");
    }

    #[test]
    fn paint_resamples_the_photo_through_the_placement_in_linear_light() {
        let b = set(1.0, 1);
        let decode = |v: u8| (v as f32 / 255.0).powf(2.2);
        // Image = photo shifted by (+10, +5): image pixel (x, y) shows photo pixel (x - 10, y - 5).
        let placement = PhotoPlacement {
            photo: "a".into(),
            mirrored: false,
            photo_to_image: Similarity2::from_parts(1.0, 0.0, 10.0, 5.0),
            landmark_rms: 0.0,
        };
        let mut canvas = Canvas::new(120, 130, [0.5; 3]);
        b.paint(&placement, &mut canvas).unwrap();
        let at = |c: &Canvas, x: usize, y: usize| c.data[y * c.width + x];
        let photo = gradient(100, 110);
        for (x, y) in [(10, 5), (40, 60), (109, 114)] {
            let p = photo.get_pixel(x as u32 - 10, y as u32 - 5).0;
            let got = at(&canvas, x, y);
            for c in 0..3 {
                assert!((got[c] - decode(p[c])).abs() < 1e-5, "({x}, {y}) channel {c}");
            }
        }
        // Outside the photo the canvas keeps its value.
        assert_eq!(at(&canvas, 3, 3), [0.5; 3]);
        assert_eq!(at(&canvas, 115, 120), [0.5; 3]);
        // Halfway between two photo pixels: the mean of the two in linear light.
        let half = PhotoPlacement {
            photo_to_image: Similarity2::from_parts(1.0, 0.0, 0.5, 0.0),
            ..placement.clone()
        };
        let mut c2 = Canvas::new(50, 50, [0.0; 3]);
        b.paint(&half, &mut c2).unwrap();
        let want = 0.5 * (decode(photo.get_pixel(20, 7).0[0]) + decode(photo.get_pixel(21, 7).0[0]));
        assert!((at(&c2, 21, 7)[0] - want).abs() < 1e-5);
        // Mirrored: image pixel x shows photo pixel (width - 1 - x).
        let mirrored = PhotoPlacement {
            mirrored: true,
            photo_to_image: Similarity2::identity(),
            ..placement.clone()
        };
        let mut c3 = Canvas::new(100, 110, [0.0; 3]);
        b.paint(&mirrored, &mut c3).unwrap();
        assert!((at(&c3, 7, 9)[0] - decode(photo.get_pixel(92, 9).0[0])).abs() < 1e-5);
        // An unknown photo is an error, not a panic.
        let unknown = PhotoPlacement {
            photo: "missing".into(),
            ..placement
        };
        let e = b.paint(&unknown, &mut c3).unwrap_err().to_string();
        assert!(e.contains("missing"), "{e}");
    }

    #[test]
    fn mirrored_landmarks_renumber_left_and_right() {
        let b = set(1.0, 1);
        let p = &b.photos[0];
        let mirror = LandmarkScheme::ibug68().mirror;
        for (k, &j) in mirror.iter().enumerate() {
            let a = p.landmarks.point(k);
            let m = p.mirrored.point(j);
            assert_eq!(m, [99.0 - a[0], a[1]]);
        }
    }
}
