"""How noisy are a dataset's path-length labels? k-nearest-neighbour regression (median of
the k nearest training poses' labels, translation in metres plus 0.05 x the 6D rotation
entries) on a held-out split by trajectory, beside the mean predictor. If even a million
neighbours cannot predict a pose's label, no network can: the label at a pose depends
on which goal its trajectory went to (the paper samples a start around one goal).

Run: pip install numpy pyarrow; python3 label_noise.py DATASET_DIR [FILES] (exact k-NN in
NumPy, 50 queries at a time)
"""
import glob, sys
import numpy as np, pyarrow.parquet as pq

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
A, B = Xt * w, Xv[idx] * w
A64 = A.astype(np.float64)
a2 = (A64 ** 2).sum(1)
print(f'{len(Xt)} training poses; mean predictor L1 {np.abs(Yt.mean() - Yv[idx]).mean():.4f} m')


def nearest(k):
    """Indices of each held-out query's k nearest training poses, nearest first."""
    out = []
    for i in range(0, len(B), 50):
        q = B[i:i + 50].astype(np.float64)
        d2 = a2[None, :] - 2.0 * q @ A64.T + (q ** 2).sum(1)[:, None]
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        order = np.argsort(np.take_along_axis(d2, part, 1), axis=1)
        out.append(np.take_along_axis(part, order, 1))
    return np.concatenate(out)


near = nearest(20)
for k in [1, 5, 20]:
    p = np.median(Yt[near[:, :k]], 1)
    print(f'{k}-NN L1 {np.abs(p - Yv[idx]).mean():.4f} m')
