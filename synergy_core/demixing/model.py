"""A learned synergy model: sources, per-style weights and delays, means, rig.

Stored as two files beside each other, never pickled: ``<stem>.npz`` (the arrays,
read with ``allow_pickle=False``) and ``<stem>.json`` (names, skeleton, sampling,
provenance, the file-format version and the SHA-256 of the ``.npz``). Offline
reconstruction follows eq. (4.1):

    x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij)
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.body.skeleton import Skeleton
from synergy_core.demixing.shifts import mix
from synergy_core.errors import ModelFileError, SynergyError

FORMAT = "synergy-lab model"
FORMAT_VERSION = 2  # 2: the header's motion content is covered by "content_sha256"
#: Header keys that change the synthesised motion, covered by ``content_sha256``.
_CONTENT_KEYS = ("arrays", "arrays_sha256", "method", "T", "styles", "dof_labels", "skeleton")
METHODS = ("anechoic", "pca", "ica")
#: Style labels of gait cycles (:func:`synergy_core.body.gait.label_style`).
GAIT_LABELS = ("straight", "turn-left", "turn-right", "slow-crouched", "fast", "run")
_ARRAYS = ("sources", "periodic", "means", "weights", "delays", "period_s")


class ModelError(SynergyError, ValueError):
    """A model's arrays do not fit together, or a style does not exist."""


@dataclass
class SynergyModel:
    """Synergies learned from S styles on D degrees of freedom with n sources.

    Attributes
    ----------
    sources : ndarray, shape (n, T)
        Unit-norm sources (for PCA: the principal time courses).
    periodic : ndarray of bool, shape (n,)
        Periodic (circular shifts) or non-periodic (linear shifts) source.
    styles : list of str, length S
    dof_labels : list of str, length D
        ``"joint.x|y|z"`` rotation-vector components (radians).
    means : ndarray, shape (S, D)
        Mean angle of every DOF in every style, radians.
    weights : ndarray, shape (S, D, n)
    delays : ndarray, shape (S, D, n)
        Samples of T, ambiguity-corrected (eq. 5.3); zeros for PCA and ICA.
    period_s : ndarray, shape (S,)
        Gait-cycle period (or one-shot trial length) of each style, seconds.
    skeleton : Skeleton
    T : int
        Samples per cycle.
    method : {"anechoic", "pca", "ica"}
    provenance : dict
        JSON-safe description of the data and the fit (dataset, clips, Q, ...).
    """

    sources: np.ndarray
    periodic: np.ndarray
    styles: list[str]
    dof_labels: list[str]
    means: np.ndarray
    weights: np.ndarray
    delays: np.ndarray
    period_s: np.ndarray
    skeleton: Skeleton
    T: int
    method: str
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.sources = np.asarray(self.sources, float)
        self.periodic = np.asarray(self.periodic, bool)
        self.means = np.asarray(self.means, float)
        self.weights = np.asarray(self.weights, float)
        self.delays = np.asarray(self.delays, float)
        self.period_s = np.asarray(self.period_s, float)
        self.styles = [str(s) for s in self.styles]
        self.dof_labels = [str(d) for d in self.dof_labels]
        self.T = int(self.T)
        n, S, D = self.sources.shape[0], len(self.styles), len(self.dof_labels)
        expected = {
            "sources": (n, self.T),
            "periodic": (n,),
            "means": (S, D),
            "weights": (S, D, n),
            "delays": (S, D, n),
            "period_s": (S,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ModelError(
                    f"model array {name!r} has shape {getattr(self, name).shape}, expected {shape}"
                )
        if self.method not in METHODS:
            raise ModelError(f"method must be one of {METHODS}, got {self.method!r}")

    @property
    def n_sources(self) -> int:
        return self.sources.shape[0]

    @property
    def style_labels(self) -> dict[str, str]:
        """Gait label of each style that has one (``straight``, ``turn-left``, ``run``, ...).

        The labels of the cycle table the model was learned from (provenance
        ``style_labels``, written by :func:`synergy_core.demixing.learning.learning_data`);
        a style named like a gait label (a model learned per label) is its own label.
        """
        stored = self.provenance.get("style_labels", {})
        return {
            s: str(stored[s]) if s in stored else s
            for s in self.styles
            if s in stored or s in GAIT_LABELS
        }

    def resolve_style(self, name: str) -> str:
        """The model style for ``name``: a style of that name, or one labelled ``name``.

        Of several styles with the label, the one whose recording turns least
        (provenance ``turn_rate_deg_s``; the first on a tie or without rates).

        Raises
        ------
        ModelError
            Neither a style nor a label of the model; the message lists both.
        """
        if name in self.styles:
            return name
        labelled = [s for s, lab in self.style_labels.items() if lab == name]
        if not labelled:
            labels = sorted(set(self.style_labels.values()))
            raise ModelError(
                f"no style or gait label {name!r}; styles are {', '.join(self.styles)}"
                f"; labels {', '.join(labels) or 'none'}"
            )
        rates = self.provenance.get("turn_rate_deg_s", {})
        return min(labelled, key=lambda s: abs(float(rates.get(s, 0.0))))

    def style_index(self, name: str) -> int:
        """Index of style ``name``."""
        try:
            return self.styles.index(name)
        except ValueError:
            raise ModelError(f"no style {name!r}; styles are {', '.join(self.styles)}") from None

    def reconstruct(self, style: str | int) -> np.ndarray:
        """Offline reconstruction of one style, eq. (4.1), shape (T, D), radians.

        Parameters
        ----------
        style : str or int
            Style name or index.
        """
        s = self.style_index(style) if isinstance(style, str) else int(style)
        x = mix(self.sources, self.weights[s], self.delays[s], self.periodic)
        return (x + self.means[s][:, None]).T

    @classmethod
    def from_estimator(
        cls,
        estimator,
        matrix,
        skeleton: Skeleton,
        method: str,
        provenance: dict | None = None,
        correct_ambiguity: bool = True,
    ) -> SynergyModel:
        """Model of an estimator fitted with :func:`~synergy_core.demixing.evaluation.fit_matrix`.

        Parameters
        ----------
        estimator : AnechoicDemixing, PCADemixing or ICADemixing
            Fitted to the moving rows of ``matrix``.
        matrix : synergy_core.demixing.datamatrix.StyleMatrix
        skeleton : Skeleton
        method : {"anechoic", "pca", "ica"}
        provenance : dict, optional
        correct_ambiguity : bool
            Remove the delay ambiguity (eq. 5.3) and re-fit the weights.
        """
        from synergy_core.demixing.ambiguity import remove_delay_ambiguity
        from synergy_core.demixing.evaluation import full_rows

        means, weights, delays = full_rows(estimator, matrix)
        provenance = dict(provenance or {})
        provenance.setdefault("q_fit", float(estimator.q_))
        if correct_ambiguity and method == "anechoic":
            active = matrix.active
            Xc = matrix.X[active] - means[active, None]
            fix = remove_delay_ambiguity(
                Xc, estimator.sources_, delays[active], estimator.periodic_
            )
            weights[active], delays[active] = fix.weights, fix.delays
            provenance["subperiods"] = fix.subperiods.tolist()
            O = mix(estimator.sources_, fix.weights, fix.delays, estimator.periodic_)
            provenance["q_model"] = float(1 - np.linalg.norm(Xc - O) / np.linalg.norm(Xc))
        S, D, n = len(matrix.styles), len(matrix.dof_labels), estimator.sources_.shape[0]
        return cls(
            sources=estimator.sources_,
            periodic=estimator.periodic_,
            styles=matrix.styles,
            dof_labels=matrix.dof_labels,
            means=means.reshape(S, D),
            weights=weights.reshape(S, D, n),
            delays=delays.reshape(S, D, n),
            period_s=matrix.period_s,
            skeleton=skeleton,
            T=matrix.T,
            method=method,
            provenance=provenance,
        )

    # -- files ------------------------------------------------------------------------
    @staticmethod
    def _paths(path: str | Path) -> tuple[Path, Path]:
        path = Path(path)
        stem = path.with_suffix("") if path.suffix in (".npz", ".json") else path
        return stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<stem>.npz`` and ``<stem>.json`` atomically; returns both paths.

        ``path`` is the stem or either file name.
        """
        npz, meta = self._paths(path)
        with atomic_path(npz) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **{name: getattr(self, name) for name in _ARRAYS})
            digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "arrays": npz.name,
            "arrays_sha256": digest,
            "method": self.method,
            "T": self.T,
            "styles": self.styles,
            "dof_labels": self.dof_labels,
            "skeleton": self.skeleton.to_dict(),
            "provenance": self.provenance,
        }
        header["content_sha256"] = _content_sha256(header)
        with atomic_path(meta) as tmp:
            tmp.write_text(json.dumps(header, indent=1))
        return npz, meta

    @classmethod
    def load(cls, path: str | Path) -> SynergyModel:
        """Read a model written by :meth:`save` (``path``: the stem or either file).

        Raises
        ------
        ModelFileError
            If a file is missing, corrupt, from another program, of another format
            version, or the two files do not belong together.
        """
        npz, meta = cls._paths(path)
        for p in (meta, npz):
            if not p.is_file():
                raise ModelFileError(f"{p}: no such model file")
        try:
            header = json.loads(meta.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ModelFileError(f"{meta}: not a synergy-lab model header ({err})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ModelFileError(f"{meta}: not a synergy-lab model file (no format {FORMAT!r})")
        version = header.get("format_version")
        if version != FORMAT_VERSION:
            raise ModelFileError(
                f"{meta}: model format_version {version!r}; this synergy-lab reads "
                f"version {FORMAT_VERSION}. Re-run 'synergy learn' to rebuild the model."
            )
        if _content_sha256(header) != header.get("content_sha256"):
            raise ModelFileError(
                f"{meta}: the header was edited or is damaged: its styles, DOF names, skeleton "
                "offsets, method or sampling do not match its content_sha256. Re-run "
                "'synergy learn' (or restore the file)"
            )
        data = npz.read_bytes()
        if hashlib.sha256(data).hexdigest() != header.get("arrays_sha256"):
            raise ModelFileError(
                f"{npz}: contents do not match the SHA-256 recorded in {meta.name} "
                "(corrupt, or the two files do not belong together)"
            )
        try:
            with np.load(npz, allow_pickle=False) as arrays:
                values = {name: arrays[name] for name in _ARRAYS}
            return cls(
                styles=header["styles"],
                dof_labels=header["dof_labels"],
                skeleton=Skeleton.from_dict(header["skeleton"]),
                T=header["T"],
                method=header["method"],
                provenance=header.get("provenance", {}),
                **values,
            )
        except (KeyError, ValueError, zipfile.BadZipFile, TypeError) as err:
            problem = f"{type(err).__name__}: {err}"
            raise ModelFileError(f"{npz}: corrupt model file ({problem})") from None


def _content_sha256(header: dict) -> str:
    """SHA-256 of the canonical JSON of every header value that changes the motion."""
    content = {k: header.get(k) for k in _CONTENT_KEYS}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
