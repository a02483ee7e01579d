//! The networks in burn: a DGCNN encoder and an MLP head per field.

use burn::module::{Module, Param, ParamId};
use burn::nn::Linear;
use burn::tensor::activation::{leaky_relu, relu};
use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::config::ModelConfig;
use crate::weights::{Array, FIELDS, Weights, layout};

/// One EdgeConv block (see `weights` for the θ/φ form).
#[derive(Module, Debug)]
pub struct EdgeConv {
    pub theta: Linear,
    pub phi: Linear,
}

/// DGCNN: EdgeConv blocks on a k-NN graph rebuilt in each block's input space, their
/// outputs concatenated, a shared linear layer, and a max-pool over the points.
#[derive(Module, Debug)]
pub struct Encoder {
    pub edges: Vec<EdgeConv>,
    pub global: Linear,
}

/// The head: `layers` fully connected layers with ReLU between them.
#[derive(Module, Debug)]
pub struct Head {
    pub layers: Vec<Linear>,
}

/// One field: encoder and head with their own weights.
#[derive(Module, Debug)]
pub struct Field {
    pub encoder: Encoder,
    pub head: Head,
}

/// Both fields of the paper.
#[derive(Module, Debug)]
pub struct Fields {
    pub path_length: Field,
    pub collision: Field,
}

impl Encoder {
    /// `clouds` `[B, N, 3]` → global features `[B, feature]`.
    pub fn forward(&self, clouds: Tensor<3>, cfg: &ModelConfig) -> Tensor<2> {
        let [b, n, _] = clouds.dims();
        let mut x = clouds.reshape([b * n, 3]);
        let mut outs = Vec::with_capacity(self.edges.len());
        for edge in &self.edges {
            let c = x.dims()[1];
            let space = x.clone().detach().reshape([b, n, c]);
            let max_nb = neighbour_max(edge.theta.forward(x.clone()), space, cfg.k);
            x = leaky_relu(edge.phi.forward(x) + max_nb, cfg.leaky_slope);
            outs.push(x.clone());
        }
        let f = leaky_relu(self.global.forward(Tensor::cat(outs, 1)), cfg.leaky_slope);
        f.reshape([b, n, cfg.feature])
            .max_dim(1)
            .reshape([b, cfg.feature])
    }
}

/// `max_j nb_j` over each point's k nearest neighbours in `space` `[B, N, C]`, channel by
/// channel: `[B·N, C']` from `nb` `[B·N, C']`. On the CPU backend the neighbours and, per
/// channel, the largest of them are found on the host, and one `gather` takes the
/// values, so the backward pass scatters B·N·C' gradients; selecting every neighbour's
/// row and taking the max (GPU backends) makes and scatters k times as many.
pub fn neighbour_max(nb: Tensor<2>, space: Tensor<3>, k: usize) -> Tensor<2> {
    if crate::device::on_cpu(&space.device()) {
        let idx = knn_host_indices(space, k);
        neighbour_max_gather(nb, &idx, k)
    } else {
        neighbour_max_select(nb, knn_topk(space, k), k)
    }
}

/// [`neighbour_max`] by one `gather` of each channel's largest neighbour; `idx` the
/// neighbours' rows, k a point.
pub fn neighbour_max_gather(nb: Tensor<2>, idx: &[i32], k: usize) -> Tensor<2> {
    use rayon::prelude::*;
    let [rows, c] = nb.dims();
    let device = nb.device();
    let values = host(nb.clone());
    let mut largest = vec![0i32; rows * c];
    largest
        .par_chunks_mut(c)
        .zip(idx.par_chunks(k))
        .for_each(|(out, neighbours)| {
            let mut best = vec![f32::NEG_INFINITY; c];
            for &j in neighbours {
                let row = &values[j as usize * c..(j as usize + 1) * c];
                for ((b, o), v) in best.iter_mut().zip(out.iter_mut()).zip(row) {
                    if *v > *b {
                        *b = *v;
                        *o = j;
                    }
                }
            }
        });
    let largest = Tensor::<2, Int>::from_data(TensorData::new(largest, [rows, c]), &device);
    nb.gather(0, largest)
}

/// [`neighbour_max`] by selecting every neighbour's row and taking the max.
pub fn neighbour_max_select(nb: Tensor<2>, idx: Tensor<1, Int>, k: usize) -> Tensor<2> {
    let [rows, c] = nb.dims();
    nb.select(0, idx)
        .reshape([rows, k, c])
        .max_dim(1)
        .reshape([rows, c])
}

/// Flat indices (into the `[B·N, ·]` point rows) of each point's k nearest neighbours,
/// itself included, in feature space, `[B·N·k]`: burn's `topk` on negative squared
/// distances (GPU backends keep the data on the device).
pub fn knn_topk(x: Tensor<3>, k: usize) -> Tensor<1, Int> {
    let [b, n, _] = x.dims();
    let device = x.device();
    let sq = x.clone().powf_scalar(2.0).sum_dim(2); // [b, n, 1]
    let inner = x.clone().matmul(x.swap_dims(1, 2)); // [b, n, n]
    let neg_dist = inner.mul_scalar(2.0) - sq.clone() - sq.swap_dims(1, 2);
    let (_, idx) = neg_dist.topk_with_indices(k, 2); // [b, n, k]
    let offsets = Tensor::<1, Int>::arange(0..b as i64, &device)
        .mul_scalar(n as i64)
        .reshape([b, 1, 1]);
    (idx + offsets).reshape([b * n * k])
}

/// The same on the host: Gram matrix by GEMM, then `select_nth_unstable` per row (10×
/// faster than flex's `topk`, `cargo bench -p nmf-model --bench fields -- knn`).
pub fn knn_host(x: Tensor<3>, k: usize) -> Tensor<1, Int> {
    let [b, n, _] = x.dims();
    let device = x.device();
    let idx = knn_host_indices(x, k);
    Tensor::<1, Int>::from_data(TensorData::new(idx, [b * n * k]), &device)
}

/// [`knn_host`]'s indices on the host.
pub fn knn_host_indices(x: Tensor<3>, k: usize) -> Vec<i32> {
    use rayon::prelude::*;
    let [b, n, c] = x.dims();
    let data = host(x);
    let mut idx = vec![0i32; b * n * k];
    let mut gram = vec![0f32; n * n];
    for (cloud, out) in idx.chunks_mut(n * k).enumerate() {
        let pts = &data[cloud * n * c..(cloud + 1) * n * c];
        let sq: Vec<f32> = pts
            .chunks(c)
            .map(|p| p.iter().map(|v| v * v).sum())
            .collect();
        // The Gram matrix pts · ptsᵀ.
        crate::matmul::matmul(
            (n, n, c),
            (&mut gram, n, 1),
            false,
            (pts, c, 1),
            (pts, 1, c),
            gemm::Parallelism::Rayon(0),
        );
        let base = (cloud * n) as i32;
        out.par_chunks_mut(k)
            .zip(gram.par_chunks(n))
            .for_each(|(row_out, g)| {
                // |x_i − x_j|² up to the row's constant |x_i|².
                let mut d: Vec<(f32, u32)> = g
                    .iter()
                    .zip(&sq)
                    .enumerate()
                    .map(|(j, (gij, sj))| (sj - 2.0 * gij, j as u32))
                    .collect();
                if k < n {
                    d.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                }
                for (o, (_, j)) in row_out.iter_mut().zip(&d[..k]) {
                    *o = base + *j as i32;
                }
            });
    }
    idx
}

impl Head {
    /// Raw outputs `[M]` for poses `[M, 9]` (already normalised), pose m belonging to the
    /// cloud `cloud_of[m]` whose feature is row `cloud_of[m]` of `features` `[C, feature]`.
    /// The first layer is applied to the feature once per cloud, not once per pose.
    pub fn forward(
        &self,
        features: Tensor<2>,
        cloud_of: Tensor<1, Int>,
        poses: Tensor<2>,
    ) -> Tensor<1> {
        let first = &self.layers[0];
        let w = first.weight.val(); // burn's layout: [in, out]
        let [fin, hidden] = w.dims();
        let feat = fin - 9;
        let wf = w.clone().slice([0..feat, 0..hidden]);
        let wp = w.slice([feat..fin, 0..hidden]);
        let mut per_cloud = features.matmul(wf);
        if let Some(b) = &first.bias {
            per_cloud = per_cloud + b.val().unsqueeze_dim(0);
        }
        let mut x = relu(poses.matmul(wp) + per_cloud.select(0, cloud_of));
        let last = self.layers.len() - 1;
        for layer in &self.layers[1..last] {
            x = relu(layer.forward(x));
        }
        let out = self.layers[last].forward(x);
        let m = out.dims()[0];
        out.reshape([m])
    }
}

impl Field {
    pub fn forward(
        &self,
        clouds: Tensor<3>,
        cloud_of: Tensor<1, Int>,
        poses: Tensor<2>,
        cfg: &ModelConfig,
    ) -> Tensor<1> {
        let f = self.encoder.forward(clouds, cfg);
        self.head.forward(f, cloud_of, poses)
    }
}

impl Fields {
    /// Builds both fields from `weights` (which `weights::check` accepted). Parameter ids
    /// follow the layout order, so an optimiser state saved with one model applies to a
    /// model rebuilt from its checkpoint.
    pub fn from_weights(weights: &Weights, cfg: &ModelConfig, device: &Device) -> Fields {
        let ids: std::collections::HashMap<String, u64> = layout(cfg)
            .into_iter()
            .enumerate()
            .map(|(i, (n, _))| (n, i as u64 + 1))
            .collect();
        let linear = |name: &str, bias: bool| -> Linear {
            let w = &weights[&format!("{name}.weight")];
            let weight = param2(transpose(w), ids[&format!("{name}.weight")], device);
            let bias = bias.then(|| {
                let b = &weights[&format!("{name}.bias")];
                param1(&b.data, ids[&format!("{name}.bias")], device)
            });
            Linear { weight, bias }
        };
        let field = |f: &str| Field {
            encoder: Encoder {
                edges: (0..cfg.edge_channels.len())
                    .map(|i| EdgeConv {
                        theta: linear(&format!("{f}.encoder.edge{i}.theta"), false),
                        phi: linear(&format!("{f}.encoder.edge{i}.phi"), true),
                    })
                    .collect(),
                global: linear(&format!("{f}.encoder.global"), true),
            },
            head: Head {
                layers: (0..cfg.layers)
                    .map(|l| linear(&format!("{f}.head.{l}"), true))
                    .collect(),
            },
        };
        Fields {
            path_length: field(FIELDS[0]),
            collision: field(FIELDS[1]),
        }
    }

    /// The parameters in PyTorch's layout, under the names of `weights`.
    pub fn to_weights(&self) -> Weights {
        let mut out = Weights::new();
        let mut linear = |name: String, l: &Linear| {
            let w = l.weight.val();
            let [i, o] = w.dims();
            // burn's [in, out] → PyTorch's [out, in].
            out.insert(
                format!("{name}.weight"),
                Array {
                    shape: vec![o, i],
                    data: transposed(&host(w), i, o),
                },
            );
            if let Some(b) = &l.bias {
                out.insert(
                    format!("{name}.bias"),
                    Array {
                        shape: vec![o],
                        data: host(b.val()),
                    },
                );
            }
        };
        for (f, field) in [(FIELDS[0], &self.path_length), (FIELDS[1], &self.collision)] {
            for (i, e) in field.encoder.edges.iter().enumerate() {
                linear(format!("{f}.encoder.edge{i}.theta"), &e.theta);
                linear(format!("{f}.encoder.edge{i}.phi"), &e.phi);
            }
            linear(format!("{f}.encoder.global"), &field.encoder.global);
            for (l, layer) in field.head.layers.iter().enumerate() {
                linear(format!("{f}.head.{l}"), layer);
            }
        }
        out
    }
}

/// A float tensor's values on the host.
pub(crate) fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("float tensor data")
}

/// A row-major `rows × cols` matrix transposed.
fn transposed(data: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = data[r * cols + c];
        }
    }
    t
}

/// `[out, in]` → burn's `[in, out]` data and shape.
fn transpose(a: &Array) -> (Vec<f32>, [usize; 2]) {
    let (o, i) = (a.shape[0], a.shape[1]);
    (transposed(&a.data, o, i), [i, o])
}

fn param2((data, shape): (Vec<f32>, [usize; 2]), id: u64, device: &Device) -> Param<Tensor<2>> {
    param(
        Tensor::<2>::from_data(TensorData::new(data, shape), device),
        id,
    )
}

fn param1(data: &[f32], id: u64, device: &Device) -> Param<Tensor<1>> {
    param(
        Tensor::<1>::from_data(TensorData::new(data.to_vec(), [data.len()]), device),
        id,
    )
}

/// A parameter with a fixed id; trainable where the device records gradients.
fn param<const D: usize>(t: Tensor<D>, id: u64) -> Param<Tensor<D>> {
    let t = if t.device().is_autodiff() {
        t.require_grad()
    } else {
        t
    };
    Param::initialized(ParamId::from(id), t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_gathered_neighbour_max_has_the_values_and_gradients_of_select_and_max() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut random =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let device = Device::flex().autodiff();
        let (b, n, c_in, c, k) = (2, 50, 5, 7, 6);
        let space =
            Tensor::<3>::from_data(TensorData::new(random(b * n * c_in), [b, n, c_in]), &device);
        let nb = Tensor::<2>::from_data(TensorData::new(random(b * n * c), [b * n, c]), &device)
            .require_grad();
        let weights =
            Tensor::<2>::from_data(TensorData::new(random(b * n * c), [b * n, c]), &device);
        let idx = knn_host_indices(space, k);
        let idx_tensor =
            Tensor::<1, Int>::from_data(TensorData::new(idx.clone(), [b * n * k]), &device);
        let run = |out: Tensor<2>| {
            let grads = (out.clone() * weights.clone()).sum().backward();
            (host(out), host(nb.grad(&grads).unwrap()))
        };
        let (v_gather, g_gather) = run(neighbour_max_gather(nb.clone(), &idx, k));
        let (v_select, g_select) = run(neighbour_max_select(nb.clone(), idx_tensor, k));
        assert_eq!(v_gather, v_select);
        // Each row's gradient gathers the weights of the points whose largest neighbour it
        // is, in each channel; some rows are nobody's, so zeros and non-zeros both occur.
        assert!(g_gather.contains(&0.0) && g_gather.iter().any(|g| *g != 0.0));
        for (a, s) in g_gather.iter().zip(&g_select) {
            assert!((a - s).abs() <= 1e-6, "{a} vs {s}");
        }
    }
}
