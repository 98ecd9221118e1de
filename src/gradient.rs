//! The 3x3 Sobel image gradient, shared by the dense tracker's linearised residual (Eq. 5.9)
//! and the depth stage's pose refinement.

/// Sobel responses of a row-major `f32` image divided by 8, so they are intensity change per
/// pixel; the border is replicated. The kernels are separable (`[-1 0 1]` times `[1 2 1]`), so
/// imageproc's separable filter gives, on integer grey levels, imageproc's `horizontal_sobel` /
/// `vertical_sobel` exactly (every partial sum is a small integer, held exactly in f32) in a
/// third of the time.
pub fn sobel(width: usize, height: usize, data: Vec<f32>) -> (Vec<f32>, Vec<f32>) {
    let img: image::ImageBuffer<image::Luma<f32>, Vec<f32>> =
        image::ImageBuffer::from_raw(width as u32, height as u32, data).expect("one value per pixel");
    let per_pixel = |g: image::ImageBuffer<image::Luma<f32>, Vec<f32>>| -> Vec<f32> {
        g.into_raw().into_iter().map(|v| v / 8.0).collect()
    };
    let (diff, smooth) = ([-1.0f32, 0.0, 1.0], [1.0f32, 2.0, 1.0]);
    (
        per_pixel(imageproc::filter::separable_filter(&img, &diff, &smooth)),
        per_pixel(imageproc::filter::separable_filter(&img, &smooth, &diff)),
    )
}
