"""PyTorch counterparts of `cargo bench -p nmf-model --bench fields`: the same networks,
sizes and formulation (EdgeConv as phi·x_i + max_j theta·x_j; the head's first layer split
into a per-cloud feature part and a per-pose part; at inference the cloud feature folded
into the bias), on the same machine and threads. Also the reference DGCNN formulation
(edge features [x_j - x_i, x_i] through a 1x1 Conv2d) for context.

Run: crates/nmf-model/benches/pytorch/run.sh  (makes a venv with torch; not part of CI)
"""
import json, os, sys, time
import torch
import torch.nn as nn
import torch.nn.functional as F

THREADS = int(os.environ.get("THREADS", os.cpu_count()))
torch.set_num_threads(THREADS)
torch.manual_seed(0)
N, K, FEAT, HID, LAYERS = 1024, 20, 512, 256, 20
EDGE = [64, 64, 128, 256]

def knn(x, k):  # x [B, N, C] -> flat neighbour indices [B*N*k]
    inner = x @ x.transpose(1, 2)
    sq = (x * x).sum(-1, keepdim=True)
    neg = 2 * inner - sq - sq.transpose(1, 2)
    idx = neg.topk(k, dim=-1).indices
    b, n = x.shape[:2]
    return (idx + torch.arange(b).view(b, 1, 1) * n).reshape(-1)

class Encoder(nn.Module):  # the formulation nmf uses
    def __init__(self):
        super().__init__()
        cin, self.theta, self.phi = 3, nn.ModuleList(), nn.ModuleList()
        for c in EDGE:
            self.theta.append(nn.Linear(cin, c, bias=False)); self.phi.append(nn.Linear(cin, c)); cin = c
        self.glob = nn.Linear(sum(EDGE), FEAT)
    def forward(self, clouds):
        b, n, _ = clouds.shape
        x, outs = clouds.reshape(b * n, 3), []
        for th, ph in zip(self.theta, self.phi):
            idx = knn(x.detach().reshape(b, n, -1), K)
            nb = th(x)[idx].reshape(b * n, K, -1).max(1).values
            x = F.leaky_relu(ph(x) + nb, 0.2); outs.append(x)
        f = F.leaky_relu(self.glob(torch.cat(outs, 1)), 0.2)
        return f.reshape(b, n, FEAT).max(1).values

class ReferenceEncoder(nn.Module):  # DGCNN's get_graph_feature + Conv2d
    def __init__(self):
        super().__init__()
        cin, self.convs = 3, nn.ModuleList()
        for c in EDGE:
            self.convs.append(nn.Conv2d(2 * cin, c, 1, bias=True)); cin = c
        self.glob = nn.Conv1d(sum(EDGE), FEAT, 1)
    def forward(self, clouds):
        b, n, _ = clouds.shape
        x, outs = clouds.transpose(1, 2), []  # [B, C, N]
        for conv in self.convs:
            c = x.shape[1]
            idx = knn(x.detach().transpose(1, 2), K)
            xt = x.transpose(1, 2).reshape(b * n, c)
            nbr = xt[idx].reshape(b, n, K, c)
            ctr = xt.reshape(b, n, 1, c).expand(-1, -1, K, -1)
            e = torch.cat([nbr - ctr, ctr], 3).permute(0, 3, 1, 2)
            x = F.leaky_relu(conv(e), 0.2).max(-1).values; outs.append(x)
        return F.leaky_relu(self.glob(torch.cat(outs, 1)), 0.2).max(-1).values

class Head(nn.Module):
    def __init__(self):
        super().__init__()
        dims = [FEAT + 9] + [HID] * (LAYERS - 1) + [1]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
    def forward(self, feats, cloud_of, poses):
        w, b = self.layers[0].weight, self.layers[0].bias
        x = F.relu(poses @ w[:, FEAT:].t() + (feats @ w[:, :FEAT].t() + b)[cloud_of])
        for l in self.layers[1:-1]:
            x = F.relu(l(x))
        return self.layers[-1](x).squeeze(-1)

def timeit(fn, reps, warm=2):
    for _ in range(warm): fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter(); fn(); ts.append(time.perf_counter() - t)
    ts.sort(); return ts[len(ts) // 2]

out = {"torch": torch.__version__, "threads": THREADS}
# 1. MLP training, batch 1,024 poses (2 clouds' features), L1 loss, Adam.
head = Head()
opt = torch.optim.Adam(head.parameters(), lr=2e-3, weight_decay=1e-6)
feats = torch.randn(2, FEAT)
cloud_of = torch.arange(1024) // 512
poses, target = torch.randn(1024, 9), torch.rand(1024)
def train_step():
    opt.zero_grad(); loss = (F.softplus(head(feats, cloud_of, poses)) - target).abs().mean()
    loss.backward(); opt.step()
def forward():
    with torch.no_grad(): head(feats, cloud_of, poses)
def forward_backward():
    head.zero_grad(); (F.softplus(head(feats, cloud_of, poses)) - target).abs().mean().backward()
out["mlp_forward_s"] = timeit(forward, 20)
out["mlp_forward_backward_s"] = timeit(forward_backward, 20)
t = timeit(train_step, 20)
out["mlp_train_step_s"] = t; out["mlp_train_samples_per_s"] = 1024 / t
# 2. DGCNN forward + backward, batch 8.
for name, enc in [("dgcnn", Encoder()), ("dgcnn_reference", ReferenceEncoder())]:
    clouds = torch.randn(8, N, 3)
    def fb():
        enc.zero_grad(); enc(clouds).sum().backward()
    t = timeit(fb, 5, warm=1)
    out[f"{name}_fwd_bwd_batch8_s"] = t; out[f"{name}_fwd_bwd_per_cloud_s"] = t / 8
# 3. Inference: 15,000 poses, both fields, cloud feature folded into the first bias.
heads = [Head(), Head()]
q = torch.randn(15000, 9)
with torch.no_grad():
    folded = []
    for h in heads:
        w, b = h.layers[0].weight, h.layers[0].bias
        folded.append((w[:, FEAT:].contiguous(), b + w[:, :FEAT] @ torch.randn(FEAT)))
    def infer():
        for h, (wp, bias) in zip(heads, folded):
            x = F.relu(torch.addmm(bias, q, wp.t()))
            for l in h.layers[1:-1]:
                x = F.relu(l(x))
            h.layers[-1](x)
    out["inference_15000_s"] = timeit(infer, 20)
print(json.dumps(out, indent=1))
