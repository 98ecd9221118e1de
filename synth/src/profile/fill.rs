//! Push-pull hole filling (Gortler et al. 1996, "The Lumigraph", Sec. 3.3; the pull-push
//! pyramid): known samples are averaged down a pyramid of halved grids (pull), then every
//! unknown sample takes the coarser level's value, bilinearly upsampled (push). Smooth, fast and
//! parameter-free; it fills a texture's invented texels and the image region the original head
//! covered. It invents no detail: a large hole becomes a smooth blend of its border.

/// Fills the samples of a `width x height` grid whose `known` flag is false, in place.
pub fn push_pull(values: &mut [[f32; 3]], known: &[bool], width: usize, height: usize) {
    if width == 0 || height == 0 || !known.iter().any(|&k| k) {
        return;
    }
    let weights: Vec<f32> = known.iter().map(|&k| if k { 1.0 } else { 0.0 }).collect();
    let premul: Vec<[f32; 3]> = values
        .iter()
        .zip(&weights)
        .map(|(v, &w)| v.map(|c| c * w))
        .collect();
    let filled = level(&premul, &weights, width, height);
    for ((v, f), &k) in values.iter_mut().zip(filled).zip(known) {
        if !k {
            *v = f;
        }
    }
}

/// One pyramid level: colours premultiplied by their weights in, filled colours out.
fn level(premul: &[[f32; 3]], weight: &[f32], width: usize, height: usize) -> Vec<[f32; 3]> {
    let norm = |c: [f32; 3], w: f32| if w > 0.0 { c.map(|x| x / w) } else { [0.0; 3] };
    let complete = weight.iter().all(|&w| w >= 1.0);
    if complete || (width == 1 && height == 1) {
        return premul.iter().zip(weight).map(|(&c, &w)| norm(c, w)).collect();
    }
    // Pull: 2 x 2 box sums, weights saturating at 1 (a full coarse sample is simply known).
    let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
    let mut cp = vec![[0.0f32; 3]; cw * ch];
    let mut cwt = vec![0.0f32; cw * ch];
    for y in 0..height {
        for x in 0..width {
            let (i, j) = (y * width + x, (y / 2) * cw + x / 2);
            for k in 0..3 {
                cp[j][k] += premul[i][k];
            }
            cwt[j] += weight[i];
        }
    }
    for (c, w) in cp.iter_mut().zip(cwt.iter_mut()) {
        if *w > 1.0 {
            let s = 1.0 / *w;
            *c = c.map(|x| x * s);
            *w = 1.0;
        }
    }
    let coarse = level(&cp, &cwt, cw, ch);
    // Push: blend each sample with the bilinearly upsampled coarse value by its missing weight.
    let sample = |x: usize, y: usize| -> [f32; 3] {
        // Fine sample centre in coarse coordinates.
        let fx = ((x as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (cw - 1) as f32);
        let fy = ((y as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (ch - 1) as f32);
        let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(cw - 1), (y0 + 1).min(ch - 1));
        let (ax, ay) = (fx - x0 as f32, fy - y0 as f32);
        let c = |xx: usize, yy: usize| coarse[yy * cw + xx];
        let mut out = [0.0f32; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let top = c(x0, y0)[k] * (1.0 - ax) + c(x1, y0)[k] * ax;
            let bottom = c(x0, y1)[k] * (1.0 - ax) + c(x1, y1)[k] * ax;
            *o = top * (1.0 - ay) + bottom * ay;
        }
        out
    };
    // Weights never exceed 1 (saturated above), so a sample keeps its own (premultiplied)
    // colour and takes the missing share from the coarser level.
    let mut out = vec![[0.0f32; 3]; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let w = weight[i].min(1.0);
            let up = sample(x, y);
            for k in 0..3 {
                out[i][k] = premul[i][k] + (1.0 - w) * up[k];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_samples_stay_and_a_hole_in_a_constant_field_becomes_that_constant() {
        let (w, h) = (9, 7);
        let mut v = vec![[0.25f32, 0.5, 0.75]; w * h];
        let mut known = vec![true; w * h];
        for y in 2..5 {
            for x in 3..7 {
                known[y * w + x] = false;
                v[y * w + x] = [9.0; 3];
            }
        }
        push_pull(&mut v, &known, w, h);
        for c in &v {
            for k in 0..3 {
                assert!((c[k] - [0.25, 0.5, 0.75][k]).abs() < 1e-5, "{c:?}");
            }
        }
    }

    #[test]
    fn a_hole_between_two_values_is_filled_between_them() {
        let (w, h) = (16, 1);
        let mut v: Vec<[f32; 3]> = (0..w).map(|x| if x < 8 { [0.0; 3] } else { [1.0; 3] }).collect();
        let known: Vec<bool> = (0..w).map(|x| !(4..12).contains(&x)).collect();
        push_pull(&mut v, &known, w, h);
        assert_eq!(v[0], [0.0; 3]);
        assert_eq!(v[15], [1.0; 3]);
        for c in &v[4..12] {
            assert!(c[0] >= 0.0 && c[0] <= 1.0);
        }
        // Left of the hole's middle leans to the left value, right of it to the right one.
        assert!(v[5][0] < v[10][0]);
    }
}
