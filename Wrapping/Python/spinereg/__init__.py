"""SpineReg from Python: spine CT to X-ray / ultrasound registration.

The compiled core (spinereg._spinereg, pybind11) calls the same library
functions as the ``spinereg`` command line; this layer adds keyword options,
NumPy conversion and case reading. Reference: docs/python.md.

Conventions (as the CLI's): world space is ITK physical space (LPS, mm); a
registration result T maps intraoperative world points to CT points,
p_ct = T(p_world). NumPy arrays index images as SimpleITK does: a 3D image is
array[z, y, x], a 2D image (an X-ray) array[row, column] = array[j, i];
spacing and origin are given x first.
"""

import json
import math
import os
import random
import subprocess
import tempfile

import numpy as _np

from . import _spinereg
from ._spinereg import (
    GaussianRegistrationOptions,
    GaussianRegistrationResult,
    GradientSimilarity,
    Image,
    LabelInfo,
    PhantomCaseOptions,
    PriorRefinementOptions,
    RigidTransform,
    Rigid3DRegistrationOptions,
    UltrasoundGroupwiseRegistrationOptions,
    UltrasoundGroupwiseRegistrationResult,
    UltrasoundMeasure,
    UltrasoundOptimizer,
    UltrasoundRigidRegistrationOptions,
    UltrasoundRigidRegistrationResult,
    XRayRegistrationOptions,
    XRayRegistrationResult,
    XRayViewGeometry,
    label_info,
    rigid_pose_error,
    target_registration_error,
    vertebra_name,
    write_image,
)

__all__ = [
    "Case", "Image", "RigidTransform", "XRayViewGeometry", "read_image", "write_image", "read_case",
    "render_drr", "phantom", "register_xray", "register_us", "register_gaussian", "vertebra_tres",
    "perturbed_start", "label_info", "rigid_pose_error", "target_registration_error", "vertebra_name",
]


# ---------------------------------------------------------------- images

def _from_numpy(array, spacing=None, origin=None, direction=None, pixel_type=None):
    """An Image from a 2D or 3D NumPy array (copied). Axes are [z, y, x] (2D:
    [y, x]); spacing and origin x first; direction a DxD matrix (columns: the
    image axes in the world). pixel_type: "float32" (CT, X-ray, ultrasound) or
    "uint8" (label maps); None: uint8 for uint8 / bool arrays, float32 otherwise.
    """
    a = _np.asarray(array)
    if pixel_type is None:
        pixel_type = "uint8" if a.dtype in (_np.uint8, _np.bool_) else "float32"
    if pixel_type == "uint8" and a.dtype not in (_np.uint8, _np.bool_):
        if not _np.issubdtype(a.dtype, _np.integer) and not _np.all(_np.equal(_np.mod(a, 1), 0)):
            raise ValueError("pixel_type uint8 needs integer values")
        if a.size and (a.min() < 0 or a.max() > 255):
            raise ValueError("pixel_type uint8 needs values in [0, 255]")
        a = a.astype(_np.uint8)
    if pixel_type == "float32" and not (_np.issubdtype(a.dtype, _np.number) or a.dtype == _np.bool_):
        raise ValueError("cannot make a float32 image of a %s array" % a.dtype)
    return Image._from_numpy(a, pixel_type, spacing, origin, direction)


Image.from_numpy = staticmethod(_from_numpy)


def read_image(path, pixel_type=None, dimension=None):
    """Reads an image with the library's ReadImage (any ITK format: NIfTI,
    MetaImage, NRRD, ...). 2D files come as float32, 3D uint8 files as uint8
    (label maps), other 3D files as float32; pixel_type / dimension override."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError("cannot read image \"%s\": no such file" % path)
    return _spinereg._read_image(path, pixel_type or "", dimension or 0)


def _as_transform(t, what):
    if t is None or isinstance(t, RigidTransform):
        return t
    if isinstance(t, (str, os.PathLike)):
        return RigidTransform.read(os.fspath(t))
    m = _np.asarray(t, dtype=float)
    if m.shape != (4, 4):
        raise ValueError("%s must be a RigidTransform, a transform file or a 4x4 matrix" % what)
    return RigidTransform.from_matrix(m)


def _as_views(views):
    return [XRayViewGeometry.read_json(os.fspath(v)) if isinstance(v, (str, os.PathLike)) else v for v in views]


def _as_images(images):
    return [read_image(i) if isinstance(i, (str, os.PathLike)) else i for i in images]


# ---------------------------------------------------------------- options

def _enum_value(enum_type, value):
    if isinstance(value, enum_type):
        return value
    if isinstance(value, str):
        key = value.replace("-", "").replace("_", "").lower()
        for name, member in enum_type.__members__.items():
            if name.replace("_", "").lower() == key:
                return member
        raise ValueError("%r is not one of %s" % (value, ", ".join(n.lower() for n in enum_type.__members__)))
    raise TypeError("expected a %s or its name, not %r" % (enum_type.__name__, value))


def _options(options_type, settings):
    """An options struct with settings (snake_case field names) applied;
    nested structs take a dict, enums their names ("cmaes", "beam_patches")."""
    o = options_type() if isinstance(options_type, type) else options_type
    known = sorted(n for n in dir(type(o)) if not n.startswith("_"))
    for key, value in settings.items():
        if key not in known:
            raise TypeError("unknown option %r for %s; known: %s" % (key, type(o).__name__, ", ".join(known)))
        current = getattr(o, key)
        if isinstance(value, dict) and not isinstance(current, (dict, list)):
            _options(current, value)
            setattr(o, key, current)
            continue
        if hasattr(type(current), "__members__"):
            value = _enum_value(type(current), value)
        elif isinstance(current, list) and current and hasattr(type(current[0]), "__members__"):
            value = [_enum_value(type(current[0]), v) for v in value]
        elif isinstance(current, list) and isinstance(value, (int, float)):
            value = [value]
        setattr(o, key, value)
    return o


def _check_threads(threads):
    if not isinstance(threads, int) or threads < 0 or threads > 1024:
        raise ValueError("threads must be an integer in [0, 1024] (0 = all cores)")
    return threads


# ---------------------------------------------------------------- DRR, phantom, cases

def render_drr(ct, view, transform=None, method="siddon", step=None, threshold=None, mu_water=0.02, threads=0):
    """The DRR of a CT (HU) for one view, as `spinereg drr`: pixel = line
    integral of mu_water (1 + HU/1000), clamped at 0, from the source to each
    detector pixel centre. transform: world-to-CT (RigidTransform, 4x4 matrix
    or .tfm file). Returns a 2D float32 Image of the view's size."""
    if isinstance(view, (str, os.PathLike)):
        view = XRayViewGeometry.read_json(os.fspath(view))
    return _spinereg._render_drr(ct, view, _as_transform(transform, "transform"), method, step, threshold,
                                 mu_water, _check_threads(threads))


def phantom(directory, size="full", ultrasound=True, progress=None, threads=0, **options):
    """Writes a synthetic case as `spinereg phantom --out DIR` does: ct.nii.gz,
    labels.nii.gz, xray_ap/lat.mha, view_ap/lat.json, truth.json and (unless
    ultrasound=False) us.nii.gz and us.json. size: "full" or "small" (2 mm,
    fast). Other options: PhantomCaseOptions fields (seed, levels,
    perturb_mm, ...). Returns the directory's Case."""
    if size not in ("full", "small"):
        raise ValueError("size must be \"full\" or \"small\"")
    o = _options(PhantomCaseOptions, options)
    o.preset = size
    o.number_of_work_units = _check_threads(threads)
    directory = os.fspath(directory)
    _spinereg._write_phantom_case(directory, o, bool(ultrasound), progress)
    return read_case(directory)


class Case:
    """A case directory (docs/formats.md): its files read on first use."""

    def __init__(self, directory):
        self.directory = os.fspath(directory)
        if not os.path.isdir(self.directory):
            raise FileNotFoundError("no case directory \"%s\"" % self.directory)
        self._cache = {}

    def _get(self, key, load):
        if key not in self._cache:
            self._cache[key] = load()
        return self._cache[key]

    def path(self, name):
        return os.path.join(self.directory, name)

    @property
    def ct(self):
        return self._get("ct", lambda: read_image(self.path("ct.nii.gz"), "float32", 3))

    @property
    def labels(self):
        return self._get("labels", lambda: read_image(self.path("labels.nii.gz"), "uint8", 3))

    @property
    def xrays(self):
        """[AP, lateral] X-ray images."""
        return self._get("xrays", lambda: [read_image(self.path("xray_%s.mha" % v), "float32", 2)
                                           for v in ("ap", "lat")])

    @property
    def views(self):
        return self._get("views", lambda: [XRayViewGeometry.read_json(self.path("view_%s.json" % v))
                                           for v in ("ap", "lat")])

    @property
    def us(self):
        return self._get("us", lambda: read_image(self.path("us.nii.gz"), "float32", 3))

    @property
    def beam_direction(self):
        with open(self.path("us.json")) as f:
            return tuple(float(x) for x in json.load(f)["beam_direction"])

    @property
    def truth(self):
        """{"global": RigidTransform, "vertebrae": {label: RigidTransform},
        "scored_labels": [...], "info": dict} from truth.json (world-to-CT poses)."""
        def load():
            g, v, scored, info = _spinereg._read_case_truth(self.path("truth.json"))
            return {"global": g, "vertebrae": v, "scored_labels": scored, "info": json.loads(info)}
        return self._get("truth", load)


def read_case(directory):
    return Case(directory)


# ---------------------------------------------------------------- registrations

def register_xray(ct, xrays, views, method="vgc", optimizer="best-neighbor", labels=None, level=None,
                  init=None, threads=0, progress=None, **options):
    """Rigid 2D/3D registration (`spinereg register-xray`): the CT (or one
    labelled vertebra, level = label value or name such as "L3") to one or more
    X-rays. method: vrt, vgr, vgc, nvgc; optimizer: best-neighbor, powell,
    cmaes. Other keywords: XRayRegistrationOptions fields in snake_case
    (max_evaluations is the CLI's name for maximum_evaluations, level_check for
    check_neighbouring_levels). xrays / views: Images / XRayViewGeometry or
    file names. Returns an XRayRegistrationResult (.transform, .matrix,
    .history, .write_tfm(path), .to_json())."""
    aliases = {"max_evaluations": "maximum_evaluations", "level_check": "check_neighbouring_levels"}
    options = {aliases.get(k, k): v for k, v in options.items()}
    options.setdefault("number_of_threads", _check_threads(threads))
    o = _options(XRayRegistrationOptions, options)
    if isinstance(ct, (str, os.PathLike)):
        ct = read_image(ct, "float32", 3)
    if isinstance(labels, (str, os.PathLike)):
        labels = read_image(labels, "uint8", 3)
    return _spinereg._register_xray(ct, _as_images(xrays), _as_views(views), method, optimizer, labels, level,
                                    _as_transform(init, "init"), o, progress)


def register_us(ct, us, beam_direction, labels=None, mode="rigid", init=None, sigma=None, seed=1, threads=0,
                progress=None, **options):
    """Ultrasound-to-CT registration with LC2 (`spinereg register-us`).
    mode "rigid": one world-to-CT transform (UltrasoundRigidRegistrationResult);
    keywords: UltrasoundRigidRegistrationOptions fields. mode "groupwise"
    (labels required): the rigid step, then one rigid block per vertebra with
    the biomechanical term of weight sigma (default 1); keywords:
    UltrasoundGroupwiseRegistrationOptions fields, rigid={...} for the rigid
    step's. seed and threads as the CLI's --seed / --threads (both steps)."""
    if mode not in ("rigid", "groupwise"):
        raise ValueError("mode must be \"rigid\" or \"groupwise\"")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError("seed must be an integer >= 0")
    threads = _check_threads(threads)
    beam = tuple(float(x) for x in beam_direction)
    if len(beam) != 3:
        raise ValueError("beam_direction must hold 3 numbers")
    init = _as_transform(init, "init")
    if mode == "rigid":
        if sigma is not None:
            raise ValueError("sigma applies to mode=\"groupwise\" only")
        o = _options(UltrasoundRigidRegistrationOptions, {"seed": seed, "maximum_number_of_threads": threads})
        _options(o, options)
        return _spinereg._register_us_rigid(ct, us, beam, labels, init, o, progress)
    if labels is None:
        raise ValueError("mode=\"groupwise\" needs labels (one rigid block per labelled vertebra)")
    sigma = 1.0 if sigma is None else float(sigma)
    if not (0.0 <= sigma <= 1000.0):
        raise ValueError("sigma must be a number in [0, 1000]")
    # As the CLI's defaultGroupwiseOptions: the seed and threads go to both steps.
    o = _options(UltrasoundGroupwiseRegistrationOptions, {
        "sigma": sigma, "seed": seed, "maximum_number_of_threads": threads,
        "rigid": {"seed": seed, "maximum_number_of_threads": threads}})
    _options(o, options)
    return _spinereg._register_us_groupwise(ct, us, beam, labels, init, o, progress)


def register_gaussian(ct, labels, level, xrays, views, init=None, prior=None, pose_measure="gradient", threads=0,
                      progress=None, **options):
    """The RadGS-Reg route (`spinereg register-gaussian`): the vertebra's
    Gaussian prior (cached in the file `prior` when given), its reconstruction
    from the two X-rays (AP, lateral), then 3D/3D registration. Keywords:
    GaussianRegistrationOptions fields (reconstruction={...},
    registration={...}, reconstruction_spacing, ...). Note: threads > 0 sets
    ITK's global default thread count, as the CLI does."""
    o = _options(GaussianRegistrationOptions, options)
    r = o.reconstruction
    r.pose_measure = pose_measure
    o.reconstruction = r
    return _spinereg._register_gaussian(ct, labels, level, _as_images(xrays), _as_views(views),
                                        _as_transform(init, "init"), o, os.fspath(prior) if prior else "",
                                        _check_threads(threads), progress)


# ---------------------------------------------------------------- evaluation

def vertebra_tres(case, estimate, levels=None):
    """The evaluation protocol's TRE (mm) per vertebra, as `spinereg evaluate`:
    RMS over the 8 corners of the vertebra's bounding box, placed in the world
    by its true pose (truth.json; the global pose for a vertebra without one),
    of |estimate(p) - truth(p)|. Returns {label: TRE}."""
    truth = case.truth
    estimate = _as_transform(estimate, "estimate")
    out = {}
    for info in label_info(case.labels):
        if levels and info.label not in levels:
            continue
        t = truth["vertebrae"].get(info.label, truth["global"])
        inverse = t.inverse()
        world = [inverse.transform_point(c) for c in info.corners]
        out[info.label] = target_registration_error(estimate, t, world)
    return out


def perturbed_start(truth, world_center, range_mm=10.0, range_deg=10.0, rng=None):
    """A random start of the evaluation protocol: truth o offset, the offset
    uniform in +-range_mm / +-range_deg per component about world_center
    (angles x, y, z, then translations x, y, z). rng: a random.Random (seeded
    for reproducible protocols; the CLI draws from its own std::mt19937)."""
    rng = rng or random.Random(1)
    r = math.radians(range_deg)
    a = [rng.uniform(-1.0, 1.0) * r for _ in range(3)]
    t = [rng.uniform(-1.0, 1.0) * range_mm for _ in range(3)]
    offset = RigidTransform.from_parameters(tuple(world_center), a, t)
    return _as_transform(truth, "truth").compose(offset)


def _cli():
    """The `spinereg` program beside this package: SPINEREG_CLI, else the build
    tree's bin/ (build/python/spinereg -> build/bin) or the install's
    (<prefix>/lib/pythonX.Y/*-packages/spinereg -> <prefix>/bin)."""
    env = os.environ.get("SPINEREG_CLI")
    here = os.path.dirname(os.path.abspath(__file__))
    for path in [env] if env else [os.path.join(here, "..", "..", "bin", "spinereg"),
                                   os.path.join(here, "..", "..", "..", "..", "bin", "spinereg")]:
        if path and os.access(path, os.X_OK):
            return os.path.abspath(path)
    raise FileNotFoundError("the spinereg program was not found beside the module; set SPINEREG_CLI")


def evaluate(mode, data, trials=20, seed=1, range_mm=10.0, range_deg=10.0, threads=0, **options):
    """The evaluation protocol of `spinereg evaluate MODE --data DATA`, run by
    that program (the same random starts, registrations and scores): returns
    its --json results as a dict (success_rate, trial_final_tre, ...). mode:
    "xray", "us", "groupwise" or "gaussian"; further options as keywords,
    named as the command's options with "_" for "-" (level="L3",
    views="ap", sigmas="0,1", compare_vgr=True for a flag). Errors raise
    RuntimeError with the program's one-line message."""
    if mode not in ("xray", "us", "groupwise", "gaussian"):
        raise ValueError('mode must be "xray", "us", "groupwise" or "gaussian", not %r' % (mode,))
    args = [_cli(), "evaluate", mode, "--data", os.fspath(data), "--trials", str(int(trials)), "--seed",
            str(int(seed)), "--range-mm", repr(float(range_mm)), "--range-deg", repr(float(range_deg)),
            "--threads", str(_check_threads(threads)), "--quiet"]
    for name, value in options.items():
        flag = "--" + name.replace("_", "-")
        if value is True:
            args.append(flag)
        elif value is not False and value is not None:
            args += [flag, ",".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)]
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "evaluate.json")
        r = subprocess.run(args + ["--json", out], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            raise RuntimeError(r.stderr.strip().splitlines()[-1] if r.stderr.strip() else
                               "spinereg evaluate failed (exit %d)" % r.returncode)
        with open(out) as f:
            return json.load(f)
