use super::*;

fn sample(n: usize) -> (SymPacked, DMatrix<f64>, Vec<f64>) {
    let mut m = SymPacked::new(n + 2);
    for j in 0..n {
        for i in 0..=j {
            m.set(i, j, ((i * 31 + j * 17) as f64 * 0.37).sin());
        }
    }
    let v = (0..n).map(|i| (i as f64 * 0.71).cos()).collect();
    let dense = m.to_dense(n);
    (m, dense, v)
}

#[test]
fn products_match_dense() {
    for n in [0, 1, 7, 8, 9, 30] {
        let (m, dense, v) = sample(n);
        let dv = nalgebra::DVector::from_vec(v.clone());
        let want = &dense * &dv;
        let (mut o1, mut o2) = (vec![0.0; n], vec![0.0; n]);
        mul_vec_pair((&m, &mut o1), (&m, &mut o2), n, &v);
        for i in 0..n {
            assert!((o1[i] - want[i]).abs() < 1e-12 && o1[i] == o2[i]);
        }
        let q = dv.dot(&want);
        let f = quad_form(&m, n, &v);
        assert!((f - q).abs() < 1e-11);
        let mut m2 = m.clone();
        m2.rank_one_with(n, 3.0, &v, None);
        let mut d = SymPacked::new(n + 2);
        d.set_difference(&m2, &m, n);
        let r1 = (&dv * dv.transpose()) / 3.0;
        assert!((d.to_dense(n) - r1).abs().max() < 1e-15);
        let aq = dense.abs() * dv.abs();
        assert!((m.abs_quad_form(n, &v) - dv.abs().dot(&aq)).abs() < 1e-11);
    }
}

#[test]
fn rank_one_and_move() {
    let n = 10;
    let (mut m, dense, v) = sample(n);
    m.rank_one_with(n, 2.0, &v, None);
    let dv = nalgebra::DVector::from_vec(v);
    let want = dense + &dv * dv.transpose() * 0.5;
    assert!((m.to_dense(n) - &want).abs().max() < 1e-15);
    m.move_index(n, 9, 3);
    for a in 0..9 {
        let w = if a == 3 { want[(9, 9)] } else { want[(a, 9)] };
        assert_eq!(m.get(a, 3), w);
        assert_eq!(m.get(3, a), w);
    }
}

#[test]
fn single_precision_quadratic_form_within_its_bound() {
    let u = f64::from(f32::EPSILON) / 2.0;
    for n in [0, 1, 4, 5, 8, 9, 31, 33, 36, 40, 41, 64, 67, 100, 203] {
        let mut m = SymPacked::<f32>::new(n + 1);
        for j in 0..n {
            for (i, c) in m.col_mut(j).iter_mut().enumerate() {
                let t = (i * 31 + j * 17) as f64;
                *c = ((t * 0.37).sin() * 10f64.powf(3.0 * (t * 0.11).cos())) as f32;
            }
        }
        // Kernel-vector-like: in (0, 1], some far below single precision's range.
        let v: Vec<f64> = (0..=n)
            .map(|i| (-(i as f64 * 0.9).cos().abs() * 90.0).exp())
            .collect();
        let mut v32 = vec![0.0; n + 1];
        let got = quad_form_single(&m, n, &v, &mut v32);
        let want = quad_form(&m, n, &v);
        let scale: f64 = (0..n)
            .map(|j| {
                (0..n)
                    .map(|i| (f64::from(m.col(i.max(j))[i.min(j)]) * v[i] * v[j]).abs())
                    .sum::<f64>()
            })
            .sum();
        assert!(
            (got - want).abs() <= 6.0 * u * scale,
            "n {n}: {got} vs {want}, scale {scale}"
        );
    }
}

#[test]
fn single_precision_means_within_their_bound() {
    let u = f64::from(f32::EPSILON) / 2.0;
    for (n, outputs) in [
        (0, 3),
        (1, 5),
        (7, 4),
        (8, 1),
        (33, 6),
        (40, 9),
        (100, 34),
        (203, 2),
    ] {
        let stride = n + 3;
        let alpha: Vec<f32> = (0..outputs * stride)
            .map(|i| ((i as f64 * 0.53).sin() * 10f64.powf(2.0 * (i as f64 * 0.07).cos())) as f32)
            .collect();
        // Kernel-vector-like: in (0, 1], some far below single precision's range.
        let v: Vec<f64> = (0..n)
            .map(|i| (-(i as f64 * 0.9).cos().abs() * 90.0).exp())
            .collect();
        let (mut v32, mut mean) = (vec![0.0; n], vec![f64::NAN; outputs]);
        latent_mean_single(&alpha, stride, &v, &mut v32, &mut mean);
        for (p, got) in mean.iter().enumerate() {
            let row = &alpha[p * stride..p * stride + n];
            let want = dot(row, &v);
            let scale: f64 = row
                .iter()
                .zip(&v)
                .map(|(a, b)| (f64::from(*a) * b).abs())
                .sum();
            assert!(
                (got - want).abs() <= 6.0 * u * scale,
                "n {n}, output {p}: {got} vs {want}, scale {scale}"
            );
        }
    }
}

#[test]
fn quadratic_form_is_bit_identical_to_its_scalar_order() {
    for n in [0, 1, 3, 4, 5, 8, 9, 15, 16, 17, 31, 40, 67, 130] {
        let (m, _, v) = sample(n);
        let mut m32 = SymPacked::<f32>::new(n + 2);
        for j in 0..n {
            for (to, from) in m32.col_mut(j).iter_mut().zip(m.col(j)) {
                *to = (*from * 1e3) as f32;
            }
        }
        let (a, b) = (quad_form(&m, n, &v), quad_form_body(&m, n, &v, dot));
        assert_eq!(a.to_bits(), b.to_bits(), "n {n}");
        let (a, b) = (quad_form(&m32, n, &v), quad_form_body(&m32, n, &v, dot));
        assert_eq!(a.to_bits(), b.to_bits(), "n {n}, single");
    }
}
