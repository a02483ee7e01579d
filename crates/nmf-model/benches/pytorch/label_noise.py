"""How noisy are a dataset's path-length labels? k-nearest-neighbour regression (median of
the k nearest training poses' labels, translation in metres plus 0.05 x the 6D rotation
entries) on a held-out split by trajectory, beside the mean predictor. If even a million
neighbours cannot predict a pose's label, no network can: the label at a pose depends
on which goal its trajectory went to (the paper samples a start around one goal).

Run: VENV/bin/pip install pyarrow; VENV/bin/python label_noise.py DATASET_DIR [FILES]
"""
import glob, sys
import numpy as np, pyarrow.parquet as pq, torch

d = sys.argv[1]; nfiles = int(sys.argv[2]) if len(sys.argv) > 2 else 4
cols = ['r11', 'r21', 'r31', 'r12', 'r22', 'r32', 'tx', 'ty', 'tz']
X, Y, T = [], [], []
for f in sorted(glob.glob(f'{d}/trajectories-*.parquet'))[:nfiles]:
    t = pq.read_table(f)
    X.append(np.stack([t[c].to_numpy() for c in cols], 1))
    Y.append(t['path_length'].to_numpy()); T.append(t['trajectory'].to_numpy())
X = np.concatenate(X).astype(np.float32); Y = np.concatenate(Y); T = np.concatenate(T)
val = (T % 20) == 0
Xt, Yt, Xv, Yv = X[~val], Y[~val], X[val], Y[val]
idx = np.random.default_rng(0).choice(len(Xv), 3000, replace=False)
w = np.array([0.05] * 6 + [1, 1, 1], dtype=np.float32)
A, B = torch.tensor(Xt * w), torch.tensor(Xv[idx] * w)
print(f'{len(Xt)} training poses; mean predictor L1 {np.abs(Yt.mean() - Yv[idx]).mean():.4f} m')
for k in [1, 5, 20]:
    p = np.concatenate([np.median(Yt[torch.cdist(B[i:i + 500], A).topk(k, largest=False).indices.numpy()], 1)
                        for i in range(0, len(B), 500)])
    print(f'{k}-NN L1 {np.abs(p - Yv[idx]).mean():.4f} m')
