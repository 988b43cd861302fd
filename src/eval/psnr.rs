//! PSNR under the EVSnow and the scikit-image conventions.

use super::{eval_rows, Conventions, EvalError};

/// PSNR of `pred` against `gt` in dB. `Ok(None)` when it is not finite (identical images
/// give +inf; an all-black ground truth under EVSnow's `max(GT)` rule gives -inf): such
/// values are written as `null` and left out of means.
pub fn psnr(
    pred: &image::RgbImage,
    gt: &image::RgbImage,
    conv: Conventions,
) -> Result<Option<f64>, EvalError> {
    let rows = eval_rows(pred, gt, conv)?;
    let n = pred.width() as usize * rows as usize * 3;
    let (p, g) = (&pred.as_raw()[..n], &gt.as_raw()[..n]);
    let mut se: u64 = 0;
    let mut max_gt = 0u8;
    for (&a, &b) in p.iter().zip(g) {
        let d = a as i64 - b as i64;
        se += (d * d) as u64;
        max_gt = max_gt.max(b);
    }
    let mse = se as f64 / n as f64;
    let peak = match conv {
        Conventions::Evsnow => max_gt as f64,
        Conventions::Common => 255.0,
    };
    let v = match conv {
        Conventions::Evsnow => 20.0 * (peak / mse.sqrt()).log10(),
        Conventions::Common => 10.0 * (peak * peak / mse).log10(),
    };
    Ok(v.is_finite().then_some(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: u32, h: u32, f: impl Fn(u32, u32, u32) -> u8) -> image::RgbImage {
        image::RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([f(x, y, 0), f(x, y, 1), f(x, y, 2)])
        })
    }

    #[test]
    fn identical_images_are_infinite() {
        let a = img(16, 90, |x, y, c| (x * 7 + y * 3 + c) as u8);
        assert_eq!(psnr(&a, &a, Conventions::Evsnow).unwrap(), None);
        assert_eq!(psnr(&a, &a, Conventions::Common).unwrap(), None);
    }

    #[test]
    fn constant_offset_matches_closed_form() {
        let gt = img(16, 100, |_, _, _| 200);
        let pred = img(16, 100, |_, _, _| 190);
        let e = psnr(&pred, &gt, Conventions::Evsnow).unwrap().unwrap();
        assert!((e - 20.0 * (200.0f64 / 10.0).log10()).abs() < 1e-12);
        let c = psnr(&pred, &gt, Conventions::Common).unwrap().unwrap();
        assert!((c - 10.0 * (255.0f64 * 255.0 / 100.0).log10()).abs() < 1e-12);
    }

    #[test]
    fn evsnow_ignores_the_bottom_70_rows() {
        let gt = img(8, 80, |_, _, _| 100);
        let pred = img(8, 80, |_, y, _| if y >= 10 { 0 } else { 90 });
        let e = psnr(&pred, &gt, Conventions::Evsnow).unwrap().unwrap();
        assert!((e - 20.0).abs() < 1e-12, "{e}");
    }

    #[test]
    fn size_mismatch_and_too_small_are_errors() {
        let a = img(8, 80, |_, _, _| 1);
        let b = img(8, 81, |_, _, _| 1);
        assert!(matches!(
            psnr(&a, &b, Conventions::Common),
            Err(EvalError::SizeMismatch { .. })
        ));
        let s = img(8, 70, |_, _, _| 1);
        assert!(matches!(
            psnr(&s, &s, Conventions::Evsnow),
            Err(EvalError::TooSmall { .. })
        ));
    }
}
