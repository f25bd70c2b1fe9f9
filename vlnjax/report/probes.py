"""Linear probes of view features: what a linear read-out of a feature table knows (room category, visible objects).

``fit_softmax`` / ``fit_sigmoid``: L2-regularised logistic regression on standardised features (full-batch Adam,
jitted; deterministic), multinomial for one label per row, independent binary per label for multi-label rows.
``average_precision``: the area under a label's precision-recall curve (threshold-free; the chance level is the
label's frequency).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax


def _standardise(x_fit, x_test):
    mu = x_fit.mean(0)
    sd = x_fit.std(0) + 1e-6
    return (x_fit - mu) / sd, (x_test - mu) / sd


@functools.partial(jax.jit, static_argnames=("kind", "n_out", "steps"))
def _fit(x, y, l2, kind: str, n_out: int, steps: int):
    w = jnp.zeros((x.shape[1], n_out), jnp.float32)
    b = jnp.zeros((n_out,), jnp.float32)
    opt = optax.adam(0.05)

    def loss(p):
        logits = x @ p[0] + p[1]
        if kind == "softmax":
            data = optax.softmax_cross_entropy_with_integer_labels(logits, y).mean()
        else:
            data = optax.sigmoid_binary_cross_entropy(logits, y).mean() * n_out
        return data + l2 * jnp.sum(p[0] ** 2)

    def step(carry, _):
        p, s = carry
        g = jax.grad(loss)(p)
        u, s = opt.update(g, s, p)
        return (optax.apply_updates(p, u), s), None

    (p, _), _ = jax.lax.scan(step, ((w, b), opt.init((w, b))), None, length=steps)
    return p


def fit_softmax(x_fit, y_fit, x_test, n_classes: int, l2: float = 1e-3, steps: int = 300):
    """Multinomial logistic regression; returns the test logits ``[N_test, n_classes]``."""
    a, t = _standardise(np.asarray(x_fit, np.float32), np.asarray(x_test, np.float32))
    w, b = _fit(jnp.asarray(a), jnp.asarray(y_fit, jnp.int32), l2, "softmax", n_classes, steps)
    return np.asarray(jnp.asarray(t) @ w + b)


def fit_sigmoid(x_fit, y_fit, x_test, l2: float = 1e-3, steps: int = 300):
    """One binary logistic regression per label column of ``y_fit [N, L]``; returns test logits ``[N_test, L]``."""
    a, t = _standardise(np.asarray(x_fit, np.float32), np.asarray(x_test, np.float32))
    y = np.asarray(y_fit, np.float32)
    w, b = _fit(jnp.asarray(a), jnp.asarray(y), l2, "sigmoid", y.shape[1], steps)
    return np.asarray(jnp.asarray(t) @ w + b)


def average_precision(score: np.ndarray, label: np.ndarray) -> float:
    """AP of one label: mean over the positives of the precision at their rank (nan without positives)."""
    label = np.asarray(label, bool)
    if not label.any():
        return float("nan")
    order = np.argsort(-np.asarray(score), kind="stable")
    hits = label[order]
    prec = np.cumsum(hits) / np.arange(1, len(hits) + 1)
    return float(prec[hits].mean())


def multilabel_scores(logits: np.ndarray, labels: np.ndarray) -> dict:
    """mAP over the labels with positives (and its chance: the mean label frequency), micro F1 at 0.5."""
    y = np.asarray(labels, bool)
    aps = [average_precision(logits[:, c], y[:, c]) for c in range(y.shape[1]) if y[:, c].any()]
    pred = logits > 0
    tp = float((pred & y).sum())
    p, r = tp / max(float(pred.sum()), 1.0), tp / max(float(y.sum()), 1.0)
    return {"mAP": float(np.mean(aps)), "mAP_chance": float(y[:, y.any(0)].mean(0).mean()),
            "micro_f1": 2 * p * r / max(p + r, 1e-12), "labels_scored": len(aps)}
