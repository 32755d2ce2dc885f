/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg._spinereg: the pybind11 extension behind the `spinereg` Python
// package (Wrapping/Python/spinereg/__init__.py adds the keyword-argument
// layer). One translation unit, so the module builds in one compile. Every
// function here mirrors what the `spinereg` command line does with the same
// library call (Modules/Applications/src), so that Python and the CLI give the
// same results; docs/python.md is the reference.
#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkUltrasoundAcquisitionSimulator.h"
#include "itkXRayViewGeometry.h"

#include "itkAffineTransform.h"
#include "itkImageIOFactory.h"
#include "itkMultiThreaderBase.h"
#include "vnl/vnl_det.h"

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace pybind11::literals;
using namespace itk::spinereg;

namespace
{
using Float3 = itk::Image<float, 3>;
using Float2 = itk::Image<float, 2>;
using UChar3 = itk::Image<unsigned char, 3>;
using UChar2 = itk::Image<unsigned char, 2>;
static_assert(std::is_same<Float3, CTImageType>::value, "CT images are float 3D");
static_assert(std::is_same<UChar3, LabelImageType>::value, "label maps are uint8 3D");
static_assert(std::is_same<Float2, ProjectionImageType>::value, "X-rays are float 2D");

template <typename TPixel>
const char *
PixelName();
template <>
const char *
PixelName<float>()
{
  return "float32";
}
template <>
const char *
PixelName<unsigned char>()
{
  return "uint8";
}

/** An ITK image of one of the supported types (float or uint8, 2D or 3D),
 * shared with ITK by smart pointer: no copy when passed to the library. */
class PyImage
{
public:
  itk::DataObject::Pointer Data;
  unsigned int             Dimension{ 0 };
  std::string              Pixel;

  template <typename TImage>
  static PyImage
  Wrap(TImage * image)
  {
    PyImage p;
    p.Data = image;
    p.Dimension = TImage::ImageDimension;
    p.Pixel = PixelName<typename TImage::PixelType>();
    return p;
  }

  std::string
  Describe() const
  {
    return std::to_string(Dimension) + "D " + Pixel;
  }

  /** Calls f with the typed image pointer. */
  template <typename F>
  auto
  Visit(F && f) const
  {
    if (auto * a = dynamic_cast<Float3 *>(Data.GetPointer()))
      return f(a);
    if (auto * b = dynamic_cast<Float2 *>(Data.GetPointer()))
      return f(b);
    if (auto * c = dynamic_cast<UChar3 *>(Data.GetPointer()))
      return f(c);
    if (auto * d = dynamic_cast<UChar2 *>(Data.GetPointer()))
      return f(d);
    throw std::runtime_error("spinereg.Image holds no image");
  }
};

/** The typed image of a PyImage argument; ValueError naming `what` otherwise. */
template <typename TImage>
TImage *
As(const PyImage & image, const std::string & what)
{
  auto * p = dynamic_cast<TImage *>(image.Data.GetPointer());
  if (!p)
  {
    throw py::value_error(what + " must be a " + std::to_string(TImage::ImageDimension) + "D " +
                          PixelName<typename TImage::PixelType>() + " spinereg.Image, not " + image.Describe() +
                          (std::is_same<typename TImage::PixelType, unsigned char>::value
                             ? " (label maps: Image.from_numpy(array, pixel_type=\"uint8\"))"
                             : ""));
  }
  return p;
}

template <typename TImage>
TImage *
AsOptional(const std::optional<PyImage> & image, const std::string & what)
{
  return image ? As<TImage>(*image, what) : nullptr;
}

/** An ITK input check (CheckImageIsUsable and the like) reported as ValueError. */
template <typename F>
auto
CheckInput(F && f) -> decltype(f())
{
  try
  {
    return f();
  }
  catch (const itk::ExceptionObject & e)
  {
    throw py::value_error(e.GetDescription());
  }
}

// ---------------------------------------------------------------- images

template <typename TImage>
py::array
ToNumPy(TImage * image, bool copy, py::handle owner)
{
  using PixelType = typename TImage::PixelType;
  constexpr unsigned int   D = TImage::ImageDimension;
  const auto               size = image->GetBufferedRegion().GetSize();
  std::vector<py::ssize_t> shape(D), strides(D);
  py::ssize_t              stride = sizeof(PixelType);
  for (unsigned int k = 0; k < D; ++k)
  {
    // NumPy's axis order is ITK's reversed: [z, y, x] (as SimpleITK's GetArrayFromImage).
    shape[D - 1 - k] = static_cast<py::ssize_t>(size[k]);
    strides[D - 1 - k] = stride;
    stride *= static_cast<py::ssize_t>(size[k]);
  }
  if (copy)
  {
    py::array_t<PixelType> out(shape);
    std::memcpy(out.mutable_data(),
                image->GetBufferPointer(),
                image->GetBufferedRegion().GetNumberOfPixels() * sizeof(PixelType));
    return std::move(out);
  }
  return py::array_t<PixelType>(shape, strides, image->GetBufferPointer(), owner);
}

template <unsigned int D>
void
SetGeometry(itk::ImageBase<D> *                        image,
            const std::optional<std::vector<double>> & spacing,
            const std::optional<std::vector<double>> & origin,
            const std::optional<py::array_t<double>> & direction)
{
  const std::string dim = std::to_string(D);
  if (spacing)
  {
    if (spacing->size() != D)
    {
      throw py::value_error("spacing must hold " + dim + " numbers (x first), not " + std::to_string(spacing->size()));
    }
    typename itk::ImageBase<D>::SpacingType s;
    for (unsigned int k = 0; k < D; ++k)
    {
      if (!((*spacing)[k] > 0.0) || !std::isfinite((*spacing)[k]))
      {
        throw py::value_error("spacing must be positive and finite");
      }
      s[k] = (*spacing)[k];
    }
    image->SetSpacing(s);
  }
  if (origin)
  {
    if (origin->size() != D)
    {
      throw py::value_error("origin must hold " + dim + " numbers (x first), not " + std::to_string(origin->size()));
    }
    typename itk::ImageBase<D>::PointType o;
    for (unsigned int k = 0; k < D; ++k)
    {
      if (!std::isfinite((*origin)[k]))
      {
        throw py::value_error("origin must be finite");
      }
      o[k] = (*origin)[k];
    }
    image->SetOrigin(o);
  }
  if (direction)
  {
    const auto & a = *direction;
    if (a.ndim() != 2 || a.shape(0) != D || a.shape(1) != D)
    {
      throw py::value_error("direction must be a " + dim + "x" + dim + " matrix");
    }
    typename itk::ImageBase<D>::DirectionType m;
    auto                                      r = a.unchecked<2>();
    for (unsigned int i = 0; i < D; ++i)
    {
      for (unsigned int j = 0; j < D; ++j)
      {
        if (!std::isfinite(r(i, j)))
        {
          throw py::value_error("direction must be finite");
        }
        m[i][j] = r(i, j);
      }
    }
    if (!(std::abs(vnl_det(m.GetVnlMatrix())) > 1e-12))
    {
      throw py::value_error("direction must be an invertible matrix");
    }
    image->SetDirection(m);
  }
}

template <typename TPixel, unsigned int D>
PyImage
FromNumPyTyped(const py::array &                          in,
               const std::optional<std::vector<double>> & spacing,
               const std::optional<std::vector<double>> & origin,
               const std::optional<py::array_t<double>> & direction)
{
  using ImageType = itk::Image<TPixel, D>;
  const auto a = py::array_t<TPixel, py::array::c_style | py::array::forcecast>::ensure(in);
  if (!a)
  {
    throw py::error_already_set();
  }
  typename ImageType::SizeType size;
  for (unsigned int k = 0; k < D; ++k)
  {
    size[k] = static_cast<itk::SizeValueType>(a.shape(D - 1 - k));
    if (size[k] == 0)
    {
      throw py::value_error("the array is empty (a zero-length axis)");
    }
  }
  auto image = ImageType::New();
  image->SetRegions(size);
  SetGeometry<D>(image, spacing, origin, direction);
  image->Allocate();
  std::memcpy(image->GetBufferPointer(), a.data(), a.size() * sizeof(TPixel));
  return PyImage::Wrap(image.GetPointer());
}

PyImage
FromNumPy(const py::array &                          a,
          const std::string &                        pixel,
          const std::optional<std::vector<double>> & spacing,
          const std::optional<std::vector<double>> & origin,
          const std::optional<py::array_t<double>> & direction)
{
  if (a.ndim() != 2 && a.ndim() != 3)
  {
    throw py::value_error("spinereg.Image.from_numpy needs a 2D or 3D array, not " + std::to_string(a.ndim()) + "D");
  }
  if (pixel == "uint8")
  {
    if (a.ndim() == 3)
      return FromNumPyTyped<unsigned char, 3>(a, spacing, origin, direction);
    return FromNumPyTyped<unsigned char, 2>(a, spacing, origin, direction);
  }
  if (pixel == "float32")
  {
    if (a.ndim() == 3)
      return FromNumPyTyped<float, 3>(a, spacing, origin, direction);
    return FromNumPyTyped<float, 2>(a, spacing, origin, direction);
  }
  throw py::value_error("pixel_type must be \"float32\" or \"uint8\", not \"" + pixel + "\"");
}

/** Reads with the library's ReadImage: 2D files as float, 3D files of
 * unsigned 8-bit pixels as uint8 (label maps), other 3D files as float;
 * `pixel` ("float32" or "uint8") and `dimension` override the choice. */
PyImage
ReadAnyImage(const std::string & fileName, const std::string & pixel, unsigned int dimension, const std::string & what)
{
  std::string  p = pixel;
  unsigned int d = dimension;
  if (p.empty() || d == 0)
  {
    auto io = itk::ImageIOFactory::CreateImageIO(fileName.c_str(), itk::IOFileModeEnum::ReadMode);
    if (io)
    {
      io->SetFileName(fileName);
      try
      {
        io->ReadImageInformation();
      }
      catch (const itk::ExceptionObject &)
      {
        io = nullptr; // ReadImage below reports the problem with the library's message
      }
    }
    if (io)
    {
      unsigned int nd = io->GetNumberOfDimensions();
      while (nd > 2 && io->GetDimensions(nd - 1) == 1)
      {
        --nd; // a 2D image stored with a trailing axis of length 1
      }
      if (d == 0)
      {
        d = nd <= 2 ? 2 : 3;
      }
      if (p.empty())
      {
        p = (d == 3 && io->GetComponentType() == itk::IOComponentEnum::UCHAR) ? "uint8" : "float32";
      }
    }
    // Unknown to the factories (e.g. a folder): a 3D float image (a CT) by default.
    d = d == 0 ? 3 : d;
    p = p.empty() ? "float32" : p;
  }
  if (d != 2 && d != 3)
  {
    throw py::value_error("dimension must be 2 or 3");
  }
  py::gil_scoped_release nogil;
  if (p == "float32")
  {
    return d == 3 ? PyImage::Wrap(ReadImage<Float3>(fileName, what).GetPointer())
                  : PyImage::Wrap(ReadImage<Float2>(fileName, what).GetPointer());
  }
  if (p == "uint8")
  {
    return d == 3 ? PyImage::Wrap(ReadImage<UChar3>(fileName, what).GetPointer())
                  : PyImage::Wrap(ReadImage<UChar2>(fileName, what).GetPointer());
  }
  throw std::invalid_argument("pixel_type must be \"float32\" or \"uint8\", not \"" + p + "\"");
}

// ---------------------------------------------------------------- transforms

/** A rigid world-to-CT pose (itk::Euler3DTransform): p_ct = T(p_world). */
struct PyRigid
{
  RigidTransformType::Pointer T;
};

PyRigid
NewRigid(const RigidTransformType * t)
{
  if (!t)
  {
    throw std::runtime_error("no transform");
  }
  auto copy = RigidTransformType::New();
  copy->SetFixedParameters(t->GetFixedParameters());
  copy->SetParameters(t->GetParameters());
  return PyRigid{ copy };
}

py::array_t<double>
RigidMatrix(const PyRigid & r)
{
  py::array_t<double> m({ 4, 4 });
  auto                w = m.mutable_unchecked<2>();
  const auto &        R = r.T->GetMatrix();
  const auto &        o = r.T->GetOffset();
  for (unsigned int i = 0; i < 3; ++i)
  {
    for (unsigned int j = 0; j < 3; ++j)
    {
      w(i, j) = R[i][j];
    }
    w(i, 3) = o[i];
    w(3, i) = 0.0;
  }
  w(3, 3) = 1.0;
  return m;
}

PyRigid
RigidFromMatrix(const py::array_t<double> & m, const std::array<double, 3> & center)
{
  if (m.ndim() != 2 || m.shape(0) != 4 || m.shape(1) != 4)
  {
    throw py::value_error("a rigid transform needs a 4x4 matrix");
  }
  auto r = m.unchecked<2>();
  for (unsigned int i = 0; i < 4; ++i)
  {
    for (unsigned int j = 0; j < 4; ++j)
    {
      if (!std::isfinite(r(i, j)))
      {
        throw py::value_error("the 4x4 matrix holds a non-finite value");
      }
    }
  }
  if (std::abs(r(3, 0)) + std::abs(r(3, 1)) + std::abs(r(3, 2)) + std::abs(r(3, 3) - 1.0) > 1e-9)
  {
    throw py::value_error("the last row of a 4x4 rigid matrix must be (0, 0, 0, 1)");
  }
  auto                                              affine = itk::AffineTransform<double, 3>::New();
  itk::AffineTransform<double, 3>::MatrixType       R;
  itk::AffineTransform<double, 3>::OutputVectorType t;
  for (unsigned int i = 0; i < 3; ++i)
  {
    for (unsigned int j = 0; j < 3; ++j)
    {
      R[i][j] = r(i, j);
    }
    t[i] = r(i, 3);
  }
  affine->SetMatrix(R);
  affine->SetOffset(t);
  RigidTransformType::InputPointType c;
  for (unsigned int k = 0; k < 3; ++k)
  {
    c[k] = center[k];
  }
  try
  {
    return PyRigid{ ToRigidTransform(affine.GetPointer(), c) };
  }
  catch (const itk::ExceptionObject & e)
  {
    throw py::value_error(e.GetDescription());
  }
}

itk::Point<double, 3>
ToPoint(const std::array<double, 3> & a)
{
  itk::Point<double, 3> p;
  for (unsigned int k = 0; k < 3; ++k)
  {
    p[k] = a[k];
  }
  return p;
}

itk::Vector<double, 3>
ToVector(const std::array<double, 3> & a)
{
  itk::Vector<double, 3> v;
  for (unsigned int k = 0; k < 3; ++k)
  {
    v[k] = a[k];
  }
  return v;
}

template <typename T>
std::array<double, 3>
ToArray3(const T & p)
{
  return { { p[0], p[1], p[2] } };
}

const RigidTransformType *
OptionalRigid(const std::optional<PyRigid> & r)
{
  return r ? r->T.GetPointer() : nullptr;
}

// ---------------------------------------------------------------- progress

/** Calls the Python progress callable (or nothing for None) with
 * {"stage": ..., "fraction": ...}, taking the GIL: it is called from inside
 * released-GIL library calls, possibly from ITK's worker threads. */
class Progress
{
public:
  explicit Progress(py::object callback)
    : m_Callback(std::move(callback))
  {
    if (!m_Callback.is_none() && !PyCallable_Check(m_Callback.ptr()))
    {
      throw py::type_error("progress must be a callable or None");
    }
  }
  void
  operator()(const std::string & stage, double fraction) const
  {
    if (m_Callback.is_none())
    {
      return;
    }
    py::gil_scoped_acquire gil;
    m_Callback(py::dict("stage"_a = stage, "fraction"_a = fraction));
  }
  /** The library's Progress callback: each iteration's report as
   * {"stage", "fraction", "evaluations", "best", "seconds"}. A Python error
   * in the callable is kept (never thrown through the library's loops) and
   * raised by Rethrow() once the call has returned; later reports are skipped. */
  itk::spinereg::RegistrationProgressCallback
  Library(const std::string & prefix = "") const
  {
    if (m_Callback.is_none())
    {
      return {};
    }
    auto callback = m_Callback;
    auto error = m_Error;
    return [callback, error, prefix](const itk::spinereg::RegistrationProgress & p) {
      py::gil_scoped_acquire gil;
      if (*error)
      {
        return;
      }
      try
      {
        callback(py::dict("stage"_a = prefix + p.Stage,
                          "fraction"_a = p.Fraction,
                          "evaluations"_a = p.Evaluations,
                          "best"_a = p.BestValue,
                          "seconds"_a = p.Seconds));
      }
      catch (...)
      {
        *error = std::current_exception();
      }
    };
  }
  /** Raises the error a progress callable raised during the call, if any. */
  void
  Rethrow() const
  {
    if (*m_Error)
    {
      std::rethrow_exception(*m_Error);
    }
  }

private:
  py::object                          m_Callback;
  std::shared_ptr<std::exception_ptr> m_Error = std::make_shared<std::exception_ptr>();
};

// ---------------------------------------------------------------- results

struct PyXRayResult
{
  XRayRegistrationResult     Result;
  XRayRegistrationMethodEnum Method;
};

std::map<int, PyRigid>
VertebraTransforms(const itk::VertebraRigidParameterization * p)
{
  std::map<int, PyRigid> out;
  for (unsigned int b = 0; b < p->GetNumberOfBlocks(); ++b)
  {
    out[p->GetLabel(b)] = NewRigid(p->GetTransform(b));
  }
  return out;
}

int
ResolveLevel(const LabelImageType * labels, const py::object & level)
{
  if (level.is_none())
  {
    return 0;
  }
  if (!labels)
  {
    throw py::value_error("level needs labels");
  }
  int value = -1;
  if (py::isinstance<py::str>(level))
  {
    const auto name = level.cast<std::string>();
    value = VertebraLabelFromName(name, ComputeLabelInfo(labels));
    if (value <= 0)
    {
      throw py::value_error("level must be a vertebra name such as \"L3\" or a label value, not \"" + name + "\"");
    }
  }
  else
  {
    value = level.cast<int>();
    if (value <= 0 || value > 255)
    {
      throw py::value_error("level must be a label value in [1, 255]");
    }
  }
  CheckInput([&] { GetLabelInfo(labels, value); }); // absent label
  return value;
}

std::vector<ProjectionImageType::ConstPointer>
CheckedXRays(const std::vector<PyImage> & images, const std::vector<itk::XRayViewGeometry> & views)
{
  if (images.size() != views.size())
  {
    throw py::value_error("give one view per X-ray (got " + std::to_string(images.size()) + " X-rays and " +
                          std::to_string(views.size()) + " views)");
  }
  if (images.empty())
  {
    throw py::value_error("at least one X-ray and its view are needed");
  }
  std::vector<ProjectionImageType::ConstPointer> out;
  for (size_t k = 0; k < images.size(); ++k)
  {
    const std::string what = "X-ray " + std::to_string(k);
    auto *            x = As<ProjectionImageType>(images[k], what);
    CheckInput([&] {
      CheckImageIsUsable(x, what);
      views[k].CheckImageMatches(x, what);
    });
    out.push_back(x);
  }
  return out;
}

CTImageType *
CheckedCT(const PyImage & ct)
{
  auto * p = As<CTImageType>(ct, "ct");
  CheckInput([&] { CheckImageIsUsable(p, "CT"); });
  return p;
}

LabelImageType *
CheckedLabels(const std::optional<PyImage> & labels, const CTImageType * ct)
{
  auto * p = AsOptional<LabelImageType>(labels, "labels");
  if (p)
  {
    CheckInput([&] { CheckLabelMapMatches(ct, p); });
  }
  return p;
}

itk::Vector<double, 3>
BeamDirection(const std::array<double, 3> & b)
{
  auto         v = ToVector(b);
  const double n = v.GetNorm();
  if (!(n > 0.0) || !std::isfinite(n))
  {
    throw py::value_error("beam_direction must be a non-zero finite vector");
  }
  return v / n;
}

/** The settings the rigid and the groupwise ultrasound options share (same
 * names and meaning in both structs). */
template <typename TOptions>
void
BindUltrasoundOptionFields(py::class_<TOptions> & c)
{
  c.def(py::init<>())
    .def_readwrite("shrink_factors", &TOptions::ShrinkFactors)
    .def_readwrite("evaluations_per_level", &TOptions::EvaluationsPerLevel)
    .def_readwrite("search_range_mm", &TOptions::SearchRangeMM)
    .def_readwrite("number_of_restarts", &TOptions::NumberOfRestarts)
    .def_readwrite("minimum_overlap_fraction", &TOptions::MinimumOverlapFraction)
    .def_readwrite("epsilon", &TOptions::Epsilon)
    .def_readwrite("seed", &TOptions::Seed)
    .def_readwrite("maximum_number_of_threads", &TOptions::MaximumNumberOfThreads)
    .def_readwrite("coupling_gel", &TOptions::CouplingGel)
    .def_readwrite("air_threshold_hu", &TOptions::AirThresholdHU)
    .def_readwrite("coupling_gel_hu", &TOptions::CouplingGelHU)
    .def_readwrite("fit_bone_interface_value", &TOptions::FitBoneInterfaceValue)
    .def_readwrite("measure_per_level", &TOptions::MeasurePerLevel)
    .def_readwrite("patch_half_width_mm", &TOptions::PatchHalfWidthMM)
    .def_readwrite("field_of_view_from_non_zero", &TOptions::FieldOfViewFromNonZero);
}

/** The fields every (non-X-ray) registration result has. */
template <typename TResult>
void
BindResultFields(py::class_<TResult> & c)
{
  c.def_readonly("metric_initial", &TResult::MetricInitial)
    .def_readonly("metric_final", &TResult::MetricFinal)
    .def_readonly("evaluations", &TResult::Evaluations)
    .def_readonly("seconds", &TResult::Seconds)
    .def_readonly("converged", &TResult::Converged)
    .def_readonly("stop_reason", &TResult::StopReason)
    .def_readonly("history", &TResult::History)
    .def_readonly("history_level_starts", &TResult::HistoryLevelStarts);
}

/** A result with one world-to-CT Transform: as RigidTransform, 4x4 and .tfm. */
template <typename TResult>
void
BindRigidResultFields(py::class_<TResult> & c)
{
  c.def_property_readonly("transform", [](const TResult & r) { return NewRigid(r.Transform); })
    .def_property_readonly("matrix", [](const TResult & r) { return RigidMatrix(NewRigid(r.Transform)); })
    .def(
      "write_tfm",
      [](const TResult & r, const std::string & path) { WriteTransformAtomic(r.Transform, path); },
      "path"_a,
      "Writes the transform as an ITK transform file (.tfm, .h5, .mat) atomically.");
}

/** register_us, both modes, as `spinereg register-us`: the inputs checked as
 * the command checks them, then the library's registration (rigid or
 * groupwise, which take the same arguments) with the GIL released. */
template <typename TOptions,
          typename TResult,
          TResult (*Register)(const CTImageType *,
                              const UltrasoundImageType *,
                              const itk::Vector<double, 3> &,
                              const LabelImageType *,
                              const RigidTransformType *,
                              const TOptions &)>
TResult
RegisterUltrasoundWith(const PyImage &                ct,
                       const PyImage &                us,
                       const std::array<double, 3> &  beam,
                       const std::optional<PyImage> & labels,
                       const std::optional<PyRigid> & init,
                       const TOptions &               options,
                       py::object                     progress)
{
  auto * c = CheckedCT(ct);
  auto * l = CheckedLabels(labels, c);
  auto * u = As<UltrasoundImageType>(us, "us");
  CheckInput([&] { CheckImageIsUsable(u, "ultrasound"); });
  const auto     b = BeamDirection(beam);
  const Progress report(progress);
  TOptions       o = options;
  if constexpr (std::is_same_v<TOptions, UltrasoundGroupwiseRegistrationOptions>)
  {
    o.Rigid.Progress = report.Library("rigid ");
  }
  o.Progress = report.Library();
  TResult r;
  {
    py::gil_scoped_release nogil;
    report("register", 0.0);
    r = Register(c, u, b, l, OptionalRigid(init), o);
  }
  report.Rethrow();
  report("done", 1.0);
  return r;
}

} // namespace

PYBIND11_MODULE(_spinereg, m)
{
  m.doc() = "SpineReg: spine CT to X-ray / ultrasound registration (ITK), the compiled core of `spinereg`.";

  // The library's errors: an itk::ExceptionObject becomes a RuntimeError
  // holding its description (the one line the CLI prints).
  py::register_exception_translator([](std::exception_ptr p) {
    try
    {
      if (p)
      {
        std::rethrow_exception(p);
      }
    }
    catch (const itk::ExceptionObject & e)
    {
      PyErr_SetString(PyExc_RuntimeError, e.GetDescription());
    }
  });

  // ---------------------------------------------------------------- Image
  py::class_<PyImage>(m, "Image", "An ITK image (float32 or uint8, 2D or 3D) with its physical geometry.")
    .def_static("_from_numpy",
                &FromNumPy,
                "array"_a,
                "pixel_type"_a,
                "spacing"_a = py::none(),
                "origin"_a = py::none(),
                "direction"_a = py::none())
    .def(
      "to_numpy",
      [](py::object self) {
        const auto & im = self.cast<const PyImage &>();
        return im.Visit([&](auto * i) { return ToNumPy(i, true, self); });
      },
      "A copy of the pixels as a NumPy array, axes [z, y, x] (2D: [y, x]).")
    .def_property_readonly(
      "array",
      [](py::object self) {
        const auto & im = self.cast<const PyImage &>();
        return im.Visit([&](auto * i) { return ToNumPy(i, false, self); });
      },
      "The pixels as a writable NumPy view (no copy; keeps the image alive), axes [z, y, x].")
    .def_property_readonly("dimension", [](const PyImage & im) { return im.Dimension; })
    .def_property_readonly("pixel_type", [](const PyImage & im) { return im.Pixel; })
    .def_property_readonly("size",
                           [](const PyImage & im) {
                             return im.Visit([](auto * i) {
                               std::vector<size_t> s;
                               for (auto v : i->GetBufferedRegion().GetSize())
                                 s.push_back(v);
                               return s;
                             });
                           })
    .def_property(
      "spacing",
      [](const PyImage & im) {
        return im.Visit([](auto * i) { return std::vector<double>(i->GetSpacing().Begin(), i->GetSpacing().End()); });
      },
      [](PyImage & im, const std::vector<double> & s) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, s, std::nullopt, std::nullopt);
          return 0;
        });
      })
    .def_property(
      "origin",
      [](const PyImage & im) {
        return im.Visit([](auto * i) { return std::vector<double>(i->GetOrigin().Begin(), i->GetOrigin().End()); });
      },
      [](PyImage & im, const std::vector<double> & o) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, std::nullopt, o, std::nullopt);
          return 0;
        });
      })
    .def_property(
      "direction",
      [](const PyImage & im) {
        return im.Visit([](auto * i) {
          constexpr unsigned int D = std::decay_t<decltype(*i)>::ImageDimension;
          py::array_t<double>    out({ D, D });
          auto                   w = out.mutable_unchecked<2>();
          for (unsigned int r = 0; r < D; ++r)
            for (unsigned int c = 0; c < D; ++c)
              w(r, c) = i->GetDirection()[r][c];
          return out;
        });
      },
      [](PyImage & im, const py::array_t<double> & d) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, std::nullopt, std::nullopt, d);
          return 0;
        });
      })
    .def("__repr__", [](const PyImage & im) {
      return im.Visit([&](auto * i) {
        std::string s = "<spinereg.Image " + im.Describe() + " size (";
        const auto  z = i->GetBufferedRegion().GetSize();
        for (unsigned int k = 0; k < z.GetSizeDimension(); ++k)
          s += (k ? ", " : "") + std::to_string(z[k]);
        return s + ")>";
      });
    });

  m.def("_read_image", &ReadAnyImage, "path"_a, "pixel_type"_a = "", "dimension"_a = 0, "what"_a = "image");
  m.def(
    "write_image",
    [](const PyImage & image, const std::string & path) {
      image.Visit([&](auto * i) {
        py::gil_scoped_release nogil;
        WriteImageAtomic(i, path);
        return 0;
      });
    },
    "image"_a,
    "path"_a,
    "Writes an image atomically (temporary file, then rename; compressed) in the format of the extension.");

  // ---------------------------------------------------------------- RigidTransform
  py::class_<PyRigid>(m, "RigidTransform", "A rigid world-to-CT pose (itk::Euler3DTransform): p_ct = T(p_world).")
    .def(py::init([]() { return PyRigid{ RigidTransformType::New() }; }), "The identity.")
    .def_static("from_matrix",
                &RigidFromMatrix,
                "matrix"_a,
                "center"_a = std::array<double, 3>{ { 0, 0, 0 } },
                "From a 4x4 matrix [R t; 0 1].")
    .def_static(
      "from_parameters",
      [](const std::array<double, 3> & center,
         const std::array<double, 3> & angles,
         const std::array<double, 3> & translation) {
        return PyRigid{ MakeRigidTransform(
          ToPoint(center), angles[0], angles[1], angles[2], translation[0], translation[1], translation[2]) };
      },
      "center"_a,
      "angles"_a,
      "translation"_a,
      "Euler angles (radians, ITK's ZXY order) and translation (mm) about a centre.")
    .def_static(
      "read",
      [](const std::string & path) { return PyRigid{ ReadRigidTransform(path) }; },
      "path"_a,
      "Reads any rigid ITK transform file (.tfm, .h5, .mat).")
    .def(
      "write",
      [](const PyRigid & r, const std::string & path) { WriteTransformAtomic(r.T, path); },
      "path"_a,
      "Writes an ITK transform file (.tfm, .h5, .mat) atomically.")
    .def_property_readonly("matrix", &RigidMatrix, "4x4 world-to-CT matrix [R t; 0 1] (p_ct = R p + t).")
    .def_property_readonly("center", [](const PyRigid & r) { return ToArray3(r.T->GetCenter()); })
    .def_property_readonly("angles",
                           [](const PyRigid & r) {
                             return std::array<double, 3>{ { r.T->GetAngleX(), r.T->GetAngleY(), r.T->GetAngleZ() } };
                           })
    .def_property_readonly("translation", [](const PyRigid & r) { return ToArray3(r.T->GetTranslation()); })
    .def(
      "transform_point",
      [](const PyRigid & r, const std::array<double, 3> & p) { return ToArray3(r.T->TransformPoint(ToPoint(p))); },
      "point"_a)
    .def("inverse", [](const PyRigid & r) { return PyRigid{ InvertRigid(r.T) }; })
    .def(
      "compose",
      [](const PyRigid & a, const PyRigid & b) { return PyRigid{ ComposeRigid(a.T, b.T) }; },
      "other"_a,
      "self o other (other applied first), about other's centre.")
    .def("__repr__", [](const PyRigid & r) {
      std::ostringstream s;
      s << "<spinereg.RigidTransform angles (" << r.T->GetAngleX() << ", " << r.T->GetAngleY() << ", "
        << r.T->GetAngleZ() << ") rad, translation " << r.T->GetTranslation() << " mm, center " << r.T->GetCenter()
        << ">";
      return s.str();
    });

  m.def(
    "rigid_pose_error",
    [](const PyRigid & estimate, const PyRigid & truth, const std::array<double, 3> & reference) {
      const auto e = ComputeRigidPoseError(estimate.T, truth.T, ToPoint(reference));
      return py::make_tuple(e.TranslationMM, e.RotationDegrees);
    },
    "estimate"_a,
    "truth"_a,
    "reference"_a,
    "(translation error mm, rotation error degrees) at a reference point (ComputeRigidPoseError).");
  m.def(
    "target_registration_error",
    [](const PyRigid & estimate, const PyRigid & truth, const std::vector<std::array<double, 3>> & points) {
      PointListType p;
      for (const auto & a : points)
        p.push_back(ToPoint(a));
      return ComputeTargetRegistrationError(estimate.T, truth.T, p);
    },
    "estimate"_a,
    "truth"_a,
    "points"_a,
    "RMS over the points of |estimate(p) - truth(p)| (ComputeTargetRegistrationError).");

  // ---------------------------------------------------------------- labels and truth
  py::class_<LabelInfo>(m, "LabelInfo")
    .def_readonly("label", &LabelInfo::Label)
    .def_readonly("number_of_voxels", &LabelInfo::NumberOfVoxels)
    .def_property_readonly("centroid", [](const LabelInfo & i) { return ToArray3(i.Centroid); })
    .def_property_readonly("corners", [](const LabelInfo & i) {
      std::vector<std::array<double, 3>> c;
      for (const auto & p : i.Corners)
        c.push_back(ToArray3(p));
      return c;
    });
  m.def(
    "label_info",
    [](const PyImage & labels) { return ComputeLabelInfo(As<LabelImageType>(labels, "labels")); },
    "labels"_a,
    "Every non-zero label with its voxel count, centroid and the 8 corners of its box (world mm).");
  m.def(
    "vertebra_name", [](int label) { return VertebraName(label); }, "label"_a);
  m.def(
    "_read_case_truth",
    [](const std::string & path) {
      const auto             t = ReadCaseTruth(path);
      std::map<int, PyRigid> v;
      for (const auto & kv : t.Vertebrae)
        v[kv.first] = NewRigid(kv.second);
      return py::make_tuple(t.Global ? py::cast(NewRigid(t.Global)) : py::none(), v, t.ScoredLabels, t.InfoJSON);
    },
    "path"_a);

  // ---------------------------------------------------------------- XRayViewGeometry
  using View = itk::XRayViewGeometry;
  py::class_<View>(m, "XRayViewGeometry", "One X-ray view: a point source and a flat detector (world mm, LPS).")
    .def(py::init([](const std::array<double, 3> & source,
                     const std::array<double, 3> & detectorOrigin,
                     const std::array<double, 3> & u,
                     const std::array<double, 3> & v,
                     const std::array<double, 2> & spacing,
                     const std::array<size_t, 2> & size,
                     const std::string &           intensity) {
           View::SpacingType s;
           s[0] = spacing[0];
           s[1] = spacing[1];
           View::SizeType z{ { size[0], size[1] } };
           if (intensity != "line-integral" && intensity != "raw")
             throw py::value_error("intensity must be \"line-integral\" or \"raw\"");
           try
           {
             return View(ToPoint(source),
                         ToPoint(detectorOrigin),
                         ToVector(u),
                         ToVector(v),
                         s,
                         z,
                         intensity == "raw" ? View::IntensityType::Raw : View::IntensityType::LineIntegral);
           }
           catch (const itk::ExceptionObject & e)
           {
             throw py::value_error(e.GetDescription());
           }
         }),
         "source"_a,
         "detector_origin"_a,
         "u"_a,
         "v"_a,
         "spacing"_a,
         "size"_a,
         "intensity"_a = "line-integral")
    .def_static(
      "from_carm",
      [](double                        angle,
         double                        cranioCaudal,
         double                        sad,
         double                        sid,
         const std::array<double, 3> & isocenter,
         const std::array<size_t, 2> & size,
         const std::array<double, 2> & spacing,
         const std::array<double, 2> & principalOffset) {
        View::CArmParameters c;
        c.GantryAngleDegrees = angle;
        c.CranioCaudalAngleDegrees = cranioCaudal;
        c.SourceToIsocenterDistance = sad;
        c.SourceToDetectorDistance = sid;
        c.Isocenter = ToPoint(isocenter);
        c.DetectorSize = View::SizeType{ { size[0], size[1] } };
        c.DetectorSpacing[0] = spacing[0];
        c.DetectorSpacing[1] = spacing[1];
        c.PrincipalPointOffset = principalOffset;
        try
        {
          return View::FromCArm(c);
        }
        catch (const itk::ExceptionObject & e)
        {
          throw py::value_error(e.GetDescription());
        }
      },
      "angle"_a = 0.0,
      "cranio_caudal"_a = 0.0,
      "sad"_a = 750.0,
      "sid"_a = 1200.0,
      "isocenter"_a = std::array<double, 3>{ { 0, 0, 0 } },
      "size"_a = std::array<size_t, 2>{ { 512, 512 } },
      "spacing"_a = std::array<double, 2>{ { 0.5, 0.5 } },
      "principal_offset"_a = std::array<double, 2>{ { 0, 0 } },
      "A C-arm view (as `spinereg geometry`): gantry angle about z (0 = AP, 90 = lateral), degrees, mm.")
    .def_static(
      "from_projection_matrix",
      [](const py::array_t<double> & P, const std::array<double, 2> & spacing, const std::array<size_t, 2> & size) {
        if (P.ndim() != 2 || P.shape(0) != 3 || P.shape(1) != 4)
          throw py::value_error("a projection matrix is 3x4");
        View::ProjectionMatrixType M;
        auto                       r = P.unchecked<2>();
        for (unsigned int i = 0; i < 3; ++i)
          for (unsigned int j = 0; j < 4; ++j)
            M(i, j) = r(i, j);
        View::SpacingType s;
        s[0] = spacing[0];
        s[1] = spacing[1];
        try
        {
          return View::FromProjectionMatrix(M, s, View::SizeType{ { size[0], size[1] } });
        }
        catch (const itk::ExceptionObject & e)
        {
          throw py::value_error(e.GetDescription());
        }
      },
      "matrix"_a,
      "spacing"_a,
      "size"_a)
    .def_static("read_json", &View::ReadJSON, "path"_a, "Reads a view.json (docs/cli.md).")
    .def_static(
      "from_json", [](const std::string & text) { return View::FromJSONString(text); }, "text"_a)
    .def("write_json", &View::WriteJSON, "path"_a)
    .def("to_json", &View::ToJSONString)
    .def_property_readonly("projection_matrix",
                           [](const View & v) {
                             const auto          P = v.GetProjectionMatrix();
                             py::array_t<double> out({ 3, 4 });
                             auto                w = out.mutable_unchecked<2>();
                             for (unsigned int i = 0; i < 3; ++i)
                               for (unsigned int j = 0; j < 4; ++j)
                                 w(i, j) = P(i, j);
                             return out;
                           })
    .def_property_readonly("source", [](const View & v) { return ToArray3(v.GetSource()); })
    .def_property_readonly("detector_origin", [](const View & v) { return ToArray3(v.GetDetectorOrigin()); })
    .def_property_readonly("u", [](const View & v) { return ToArray3(v.GetDetectorU()); })
    .def_property_readonly("v", [](const View & v) { return ToArray3(v.GetDetectorV()); })
    .def_property_readonly("normal", [](const View & v) { return ToArray3(v.GetDetectorNormal()); })
    .def_property_readonly("spacing",
                           [](const View & v) {
                             return std::array<double, 2>{ { v.GetSpacing()[0], v.GetSpacing()[1] } };
                           })
    .def_property_readonly("size",
                           [](const View & v) {
                             return std::array<size_t, 2>{ { v.GetSize()[0], v.GetSize()[1] } };
                           })
    .def_property_readonly(
      "intensity",
      [](const View & v) { return v.GetIntensity() == View::IntensityType::Raw ? "raw" : "line-integral"; })
    .def_property_readonly("source_to_detector_distance", &View::GetSourceToDetectorDistance)
    .def_property_readonly("principal_point", &View::GetPrincipalPoint)
    .def_property_readonly("detector_center", [](const View & v) { return ToArray3(v.GetDetectorCenter()); })
    .def(
      "detector_point",
      [](const View & v, double i, double j) { return ToArray3(v.GetDetectorPoint(i, j)); },
      "i"_a,
      "j"_a)
    .def(
      "project",
      [](const View & v, const std::array<double, 3> & x) -> py::object {
        double i = 0, j = 0;
        if (!v.Project(ToPoint(x), i, j))
          return py::none();
        return py::make_tuple(i, j);
      },
      "point"_a,
      "Continuous pixel (i, j) of a world point, or None behind the source.")
    .def("__repr__", [](const View & v) {
      std::ostringstream s;
      s << "<spinereg.XRayViewGeometry " << v.GetSize()[0] << "x" << v.GetSize()[1] << " source " << v.GetSource()
        << ">";
      return s.str();
    });

  // ---------------------------------------------------------------- DRR
  m.def(
    "_render_drr",
    [](const PyImage &                ct,
       const View &                   view,
       const std::optional<PyRigid> & transform,
       const std::string &            method,
       std::optional<double>          step,
       std::optional<double>          threshold,
       double                         muWater,
       unsigned int                   threads) {
      // As `spinereg drr`: the same options, checks and call.
      auto *     image = As<CTImageType>(ct, "ct");
      DRROptions options;
      options.Method = CheckInput([&] { return DRRMethodFromString(method); });
      if (step && !(*step > 0.0))
        throw py::value_error("step must be a positive length in mm");
      options.Step = step ? *step : 0.0;
      if (threshold)
      {
        options.UseThreshold = true;
        options.Threshold = *threshold;
      }
      if (!(muWater > 0.0))
        throw py::value_error("mu_water must be positive");
      options.MuWater = muWater;
      options.NumberOfThreads = threads;
      ProjectionImageType::Pointer drr;
      {
        py::gil_scoped_release nogil;
        drr = RenderDRR(image, view, OptionalRigid(transform), options);
      }
      const float * p = drr->GetBufferPointer();
      const float   maximum = *std::max_element(p, p + drr->GetBufferedRegion().GetNumberOfPixels());
      if (!(maximum > 0.0f))
        throw std::runtime_error("the view does not see the CT: every ray misses it or crosses only air "
                                 "(check the view geometry and the transform)");
      return PyImage::Wrap(drr.GetPointer());
    },
    "ct"_a,
    "view"_a,
    "transform"_a = py::none(),
    "method"_a = "siddon",
    "step"_a = py::none(),
    "threshold"_a = py::none(),
    "mu_water"_a = 0.02,
    "threads"_a = 0u);

  // ---------------------------------------------------------------- phantom
  py::class_<PhantomCaseOptions>(m, "PhantomCaseOptions")
    .def(py::init<>())
    .def_readwrite("seed", &PhantomCaseOptions::Seed)
    .def_readwrite("levels", &PhantomCaseOptions::Levels)
    .def_readwrite("curvature_degrees", &PhantomCaseOptions::CurvatureDegrees)
    .def_readwrite("perturb_mm", &PhantomCaseOptions::PerturbMM)
    .def_readwrite("perturb_degrees", &PhantomCaseOptions::PerturbDegrees)
    .def_readwrite("curve_change_degrees", &PhantomCaseOptions::CurveChangeDegrees)
    .def_readwrite("curve_change_jitter_degrees", &PhantomCaseOptions::CurveChangeJitterDegrees)
    .def_readwrite("global_mm", &PhantomCaseOptions::GlobalMM)
    .def_readwrite("global_degrees", &PhantomCaseOptions::GlobalDegrees)
    .def_readwrite("preset", &PhantomCaseOptions::Preset)
    .def_readwrite("noise_sigma_hu", &PhantomCaseOptions::NoiseSigmaHU)
    .def_readwrite("detector_size", &PhantomCaseOptions::DetectorSize)
    .def_readwrite("detector_spacing_mm", &PhantomCaseOptions::DetectorSpacingMM)
    .def_readwrite("source_to_isocenter_distance", &PhantomCaseOptions::SourceToIsocenterDistance)
    .def_readwrite("source_to_detector_distance", &PhantomCaseOptions::SourceToDetectorDistance)
    .def_readwrite("tube_voltage_kvp", &PhantomCaseOptions::TubeVoltageKVp)
    .def_readwrite("photons_per_pixel", &PhantomCaseOptions::PhotonsPerPixel)
    .def_readwrite("scatter_to_primary_ratio", &PhantomCaseOptions::ScatterToPrimaryRatio)
    .def_readwrite("detector_blur_sigma_mm", &PhantomCaseOptions::DetectorBlurSigmaMM)
    .def_readwrite("material_spacing_mm", &PhantomCaseOptions::MaterialSpacingMM)
    .def_readwrite("ct_crop_margin_mm", &PhantomCaseOptions::CTCropMarginMM)
    .def_readwrite("number_of_work_units", &PhantomCaseOptions::NumberOfWorkUnits);
  m.def(
    "_write_phantom_case",
    [](const std::string & dir, PhantomCaseOptions options, bool ultrasound, py::object progress) {
      // As `spinereg phantom`: the case, then (unless no_ultrasound) its ultrasound.
      const Progress report(progress);
      options.Progress = [&report](const std::string & stage, double f) { report(stage, f); };
      py::gil_scoped_release nogil;
      WritePhantomCase(dir, options);
      if (ultrasound)
      {
        report("ultrasound", 0.0);
        UltrasoundCaseOptions us;
        us.NumberOfWorkUnits = options.NumberOfWorkUnits;
        WriteUltrasoundCase(dir, options, us);
        report("ultrasound", 1.0);
      }
    },
    "directory"_a,
    "options"_a,
    "ultrasound"_a = true,
    "progress"_a = py::none());

  // ---------------------------------------------------------------- X-ray registration
  py::enum_<GradientSimilarityEnum>(m, "GradientSimilarity")
    .value("GRADIENT_CORRELATION", GradientSimilarityEnum::GradientCorrelation)
    .value("GRADIENT_DIFFERENCE", GradientSimilarityEnum::GradientDifference)
    .value("PATTERN_INTENSITY", GradientSimilarityEnum::PatternIntensity);
  using XO = XRayRegistrationOptions;
  py::class_<XO>(m, "XRayRegistrationOptions", "RegisterXRay's settings (itkSpineRegXRayRegistration.h).")
    .def(py::init<>())
    .def_readwrite("window_minimum_hu", &XO::WindowMinimumHU)
    .def_readwrite("window_maximum_hu", &XO::WindowMaximumHU)
    .def_readwrite("mu_water", &XO::MuWater)
    .def_readwrite("significant_voxel_fraction", &XO::SignificantVoxelFraction)
    .def_readwrite("coarse_significant_voxel_fraction", &XO::CoarseSignificantVoxelFraction)
    .def_readwrite("mask_dilation_radius", &XO::MaskDilationRadius)
    .def_readwrite("similarity", &XO::Similarity)
    .def_readwrite("step_length_mm", &XO::StepLengthMM)
    .def_readwrite("coarse_render_step_factor", &XO::CoarseRenderStepFactor)
    .def_readwrite("smoothing_sigma_mm", &XO::SmoothingSigmaMM)
    .def_readwrite("coarse_pixel_mm", &XO::CoarsePixelMM)
    .def_readwrite("fine_pixel_mm", &XO::FinePixelMM)
    .def_readwrite("vgr_fine_pixel_mm", &XO::VGRFinePixelMM)
    .def_readwrite("vgr_fine_step_factor", &XO::VGRFineStepFactor)
    .def_readwrite("vgr_minimum_step", &XO::VGRMinimumStep)
    .def_readwrite("initial_step", &XO::InitialStep)
    .def_readwrite("wide_schedule_extent_mm", &XO::WideScheduleExtentMM)
    .def_readwrite("first_stage_extra_starts", &XO::FirstStageExtraStarts)
    .def_readwrite("single_view_first_stage_extra_starts", &XO::SingleViewFirstStageExtraStarts)
    .def_readwrite("check_neighbouring_levels", &XO::CheckNeighbouringLevels)
    .def_readwrite("rounds", &XO::Rounds)
    .def_readwrite("first_stage_start_offset", &XO::FirstStageStartOffset)
    .def_readwrite("cmaes_first_stage", &XO::CMAESFirstStage)
    .def_readwrite("pattern_moves", &XO::PatternMoves)
    .def_readwrite("minimum_step", &XO::MinimumStep)
    .def_readwrite("maximum_evaluations", &XO::MaximumEvaluations)
    .def_readwrite("number_of_threads", &XO::NumberOfThreads)
    .def_readwrite("cmaes_population_size", &XO::CMAESPopulationSize)
    .def_readwrite("seed", &XO::Seed);

  py::class_<PyXRayResult>(m, "XRayRegistrationResult", "What register_xray returns (the --report fields).")
    .def_property_readonly("transform", [](const PyXRayResult & r) { return NewRigid(r.Result.Transform); })
    .def_property_readonly("matrix", [](const PyXRayResult & r) { return RigidMatrix(NewRigid(r.Result.Transform)); })
    .def_property_readonly("metric_initial", [](const PyXRayResult & r) { return r.Result.MetricInitial; })
    .def_property_readonly("metric_final", [](const PyXRayResult & r) { return r.Result.MetricFinal; })
    .def_property_readonly("evaluations", [](const PyXRayResult & r) { return r.Result.Evaluations; })
    .def_property_readonly("seconds", [](const PyXRayResult & r) { return r.Result.Seconds; })
    .def_property_readonly("preprocessing_seconds",
                           [](const PyXRayResult & r) { return r.Result.PreprocessingSeconds; })
    .def_property_readonly("cpu_seconds", [](const PyXRayResult & r) { return r.Result.CPUSeconds; })
    .def_property_readonly("converged", [](const PyXRayResult & r) { return r.Result.Converged; })
    .def_property_readonly("stop_reason", [](const PyXRayResult & r) { return r.Result.StopReason; })
    .def_property_readonly("history", [](const PyXRayResult & r) { return r.Result.History; })
    .def_property_readonly("history_stage_starts", [](const PyXRayResult & r) { return r.Result.HistoryStageStarts; })
    .def_property_readonly("number_of_significant_voxels",
                           [](const PyXRayResult & r) { return r.Result.NumberOfSignificantVoxels; })
    .def_property_readonly("depth_weakly_determined",
                           [](const PyXRayResult & r) { return r.Result.DepthWeaklyDetermined; })
    .def_property_readonly("level_shift", [](const PyXRayResult & r) { return r.Result.LevelShift; })
    .def(
      "write_tfm",
      [](const PyXRayResult & r, const std::string & path) { WriteTransformAtomic(r.Result.Transform, path); },
      "path"_a)
    .def(
      "to_json",
      [](const PyXRayResult & r) { return XRayRegistrationResultToJSON(r.Result, r.Method); },
      "The --report JSON of `spinereg register-xray`.");

  m.def(
    "_register_xray",
    [](const PyImage &                 ct,
       const std::vector<PyImage> &    xrays,
       const std::vector<View> &       views,
       const std::string &             method,
       const std::string &             optimizer,
       const std::optional<PyImage> &  labels,
       const py::object &              level,
       const std::optional<PyRigid> &  init,
       const XRayRegistrationOptions & options,
       py::object                      progress) {
      // As `spinereg register-xray` (one process): PrepareXRayCT, then RegisterXRay.
      auto *         c = CheckedCT(ct);
      auto *         l = CheckedLabels(labels, c);
      const int      lv = ResolveLevel(l, level);
      auto           x = CheckedXRays(xrays, views);
      const auto     m = CheckInput([&] { return XRayRegistrationMethodFromString(method); });
      const auto     o = CheckInput([&] { return XRayOptimizerFromString(optimizer); });
      const Progress report(progress);
      PyXRayResult   out{ {}, m };
      {
        py::gil_scoped_release nogil;
        report("prepare", 0.0);
        const auto prepared =
          PrepareXRayCT(c, l, lv, options, m == XRayRegistrationMethodEnum::VRT, m == XRayRegistrationMethodEnum::VGR);
        report("register", 0.0);
        auto withProgress = options;
        withProgress.Progress = report.Library();
        out.Result = RegisterXRay(prepared, x, views, m, o, OptionalRigid(init), withProgress);
        out.Result.PreprocessingSeconds = prepared.Seconds;
        out.Result.Seconds += prepared.Seconds;
        report("done", 1.0);
      }
      report.Rethrow();
      return out;
    },
    "ct"_a,
    "xrays"_a,
    "views"_a,
    "method"_a,
    "optimizer"_a,
    "labels"_a,
    "level"_a,
    "init"_a,
    "options"_a,
    "progress"_a);

  // ---------------------------------------------------------------- ultrasound, rigid
  using UO = UltrasoundRigidRegistrationOptions;
  py::enum_<UO::OptimizerType>(m, "UltrasoundOptimizer")
    .value("CMAES", UO::OptimizerType::CMAES)
    .value("ONE_PLUS_ONE", UO::OptimizerType::OnePlusOne);
  py::enum_<UO::MeasureType>(m, "UltrasoundMeasure")
    .value("SIMULATION", UO::MeasureType::Simulation)
    .value("SIMULATION_PATCHES", UO::MeasureType::SimulationPatches)
    .value("PATCHES", UO::MeasureType::IntensityGradientPatches)
    .value("BEAM_PATCHES", UO::MeasureType::IntensityGradientBeamPatches);
  py::class_<UO> rigidOptions(m, "UltrasoundRigidRegistrationOptions", "RegisterUltrasoundRigid's settings.");
  BindUltrasoundOptionFields(rigidOptions);
  rigidOptions.def_readwrite("iterations_per_level", &UO::IterationsPerLevel)
    .def_readwrite("initial_translation_radius", &UO::InitialTranslationRadius)
    .def_readwrite("initial_rotation_radius", &UO::InitialRotationRadius)
    .def_readwrite("level_radius_factor", &UO::LevelRadiusFactor)
    .def_readwrite("optimizer", &UO::Optimizer)
    .def_readwrite("search_range_radians", &UO::SearchRangeRadians)
    .def_readwrite("population_per_level", &UO::PopulationPerLevel)
    .def_readwrite("first_level_runs", &UO::FirstLevelRuns)
    .def_readwrite("check_neighbouring_levels", &UO::CheckNeighbouringLevels)
    .def_readwrite("neighbouring_level_evaluations", &UO::NeighbouringLevelEvaluations)
    .def_readwrite("rotate_about_field_of_view", &UO::RotateAboutFieldOfView)
    .def_readwrite("crop_margin_mm", &UO::CropMarginMM)
    .def_readwrite("coarse_smoothing_factor", &UO::CoarseSmoothingFactor)
    .def_readwrite("shrink_ct_for_coarse_levels", &UO::ShrinkCTForCoarseLevels);

  using UR = UltrasoundRigidRegistrationResult;
  py::class_<UR> rigidResult(
    m, "UltrasoundRigidRegistrationResult", "What register_us(mode=\"rigid\") returns (-LC2 values).");
  BindResultFields(rigidResult);
  BindRigidResultFields(rigidResult);
  rigidResult.def_readonly("level_shift", &UR::LevelShift);

  m.def("_register_us_rigid",
        &RegisterUltrasoundWith<UO, UR, &RegisterUltrasoundRigid>,
        "ct"_a,
        "us"_a,
        "beam_direction"_a,
        "labels"_a,
        "init"_a,
        "options"_a,
        "progress"_a);

  // ---------------------------------------------------------------- ultrasound, groupwise
  using GO = UltrasoundGroupwiseRegistrationOptions;
  py::class_<GO> groupwiseOptions(
    m, "UltrasoundGroupwiseRegistrationOptions", "RegisterUltrasoundGroupwise's settings.");
  BindUltrasoundOptionFields(groupwiseOptions);
  groupwiseOptions.def_readwrite("rigid", &GO::Rigid)
    .def_readwrite("rigid_initialization", &GO::RigidInitialization)
    .def_readwrite("sigma", &GO::Sigma)
    .def_readwrite("sigma_scale_per_level", &GO::SigmaScalePerLevel)
    .def_readwrite("level_spacing_mm", &GO::LevelSpacingMM)
    .def_readwrite("rigid_level_spacing_mm", &GO::RigidLevelSpacingMM)
    .def_readwrite("initial_sigma_mm", &GO::InitialSigmaMM)
    .def_readwrite("initial_sigma_degrees", &GO::InitialSigmaDegrees)
    .def_readwrite("search_range_degrees", &GO::SearchRangeDegrees)
    .def_readwrite("population_size", &GO::PopulationSize)
    .def_readwrite("runs_per_level", &GO::RunsPerLevel)
    .def_readwrite("depth_check_shifts_mm", &GO::DepthCheckShiftsMM)
    .def_readwrite("keep_unsupported_vertebrae_at_rigid", &GO::KeepUnsupportedVertebraeAtRigid)
    .def_readwrite("soft_tissue_background", &GO::SoftTissueBackground)
    .def_readwrite("tissue_shell_mm", &GO::TissueShellMM)
    .def_readwrite("box_margin_mm", &GO::BoxMarginMM);

  using GR = UltrasoundGroupwiseRegistrationResult;
  py::class_<GR> groupwiseResult(
    m, "UltrasoundGroupwiseRegistrationResult", "What register_us(mode=\"groupwise\") returns (-BCLC2).");
  BindResultFields(groupwiseResult);
  groupwiseResult.def_property_readonly("rigid", [](const GR & r) { return NewRigid(r.Rigid); })
    .def_property_readonly(
      "vertebrae",
      [](const GR & r) { return VertebraTransforms(r.Vertebrae); },
      "{label: RigidTransform}: one world-to-CT pose per vertebra.")
    .def_property_readonly("matrices",
                           [](const GR & r) {
                             std::map<int, py::array_t<double>> out;
                             for (const auto & kv : VertebraTransforms(r.Vertebrae))
                               out[kv.first] = RigidMatrix(kv.second);
                             return out;
                           })
    .def_readonly("rigid_seconds", &GR::RigidSeconds)
    .def_readonly("lc2_initial", &GR::LC2Initial)
    .def_readonly("lc2_final", &GR::LC2Final)
    .def_readonly("energy_initial", &GR::EnergyInitial)
    .def_readonly("energy_final", &GR::EnergyFinal)
    .def_readonly("groupwise_seconds", &GR::GroupwiseSeconds)
    .def_readonly("depth_shift_mm", &GR::DepthShiftMM)
    .def_readonly("vertebrae_kept_at_rigid", &GR::VertebraeKeptAtRigid)
    .def(
      "write_transforms",
      [](const GR & r, const std::string & dir) {
        // As `spinereg register-us --mode groupwise --out DIR`.
        MakeDirectories(dir);
        WriteTransformAtomic(r.Rigid, dir + "/rigid.tfm");
        r.Vertebrae->WriteTransforms(dir);
      },
      "directory"_a,
      "Writes DIR/rigid.tfm and DIR/vertebra_<label>.tfm.");

  m.def("_register_us_groupwise",
        &RegisterUltrasoundWith<GO, GR, &RegisterUltrasoundGroupwise>,
        "ct"_a,
        "us"_a,
        "beam_direction"_a,
        "labels"_a,
        "init"_a,
        "options"_a,
        "progress"_a);

  // ---------------------------------------------------------------- Gaussian route
  py::class_<itk::PriorRefinementOptions>(m, "PriorRefinementOptions", "The reconstruction's settings.")
    .def(py::init<>())
    .def_readwrite("target_pixel_mm", &itk::PriorRefinementOptions::TargetPixelMM)
    .def_readwrite("roi_margin_mm", &itk::PriorRefinementOptions::RoiMarginMM)
    .def_readwrite("pose_iterations", &itk::PriorRefinementOptions::PoseIterations)
    .def_readwrite("pose_measure", &itk::PriorRefinementOptions::PoseMeasure)
    .def_readwrite("pose_rounds", &itk::PriorRefinementOptions::PoseRounds)
    .def_readwrite("pose_start_iterations", &itk::PriorRefinementOptions::PoseStartIterations)
    .def_readwrite("refine_iterations", &itk::PriorRefinementOptions::RefineIterations);
  py::class_<Rigid3DRegistrationOptions>(m, "Rigid3DRegistrationOptions", "The 3D/3D registration's settings.")
    .def(py::init<>())
    .def_readwrite("metric", &Rigid3DRegistrationOptions::Metric)
    .def_readwrite("iterations", &Rigid3DRegistrationOptions::Iterations)
    .def_readwrite("learning_rate", &Rigid3DRegistrationOptions::LearningRate)
    .def_readwrite("minimum_step_length", &Rigid3DRegistrationOptions::MinimumStepLength)
    .def_readwrite("shrink_factors", &Rigid3DRegistrationOptions::ShrinkFactors)
    .def_readwrite("smoothing_sigmas_mm", &Rigid3DRegistrationOptions::SmoothingSigmasMM)
    .def_readwrite("sampling_percentage", &Rigid3DRegistrationOptions::SamplingPercentage);
  using GSO = GaussianRegistrationOptions;
  py::class_<GSO>(m, "GaussianRegistrationOptions", "RegisterGaussian's settings.")
    .def(py::init<>())
    .def_readwrite("reconstruction", &GSO::Reconstruction)
    .def_readwrite("registration", &GSO::Registration)
    .def_readwrite("reconstruction_spacing", &GSO::ReconstructionSpacing)
    .def_readwrite("initialize_from_reconstruction", &GSO::InitializeFromReconstruction);

  using GSR = GaussianRegistrationResult;
  py::class_<GSR> gaussianResult(m, "GaussianRegistrationResult", "What register_gaussian returns.");
  BindResultFields(gaussianResult);
  BindRigidResultFields(gaussianResult);
  gaussianResult
    .def_property_readonly("reconstruction_transform",
                           [](const GSR & r) { return NewRigid(r.ReconstructionTransform); })
    .def_property_readonly("reconstruction", [](const GSR & r) { return PyImage::Wrap(r.Reconstruction.GetPointer()); })
    .def_readonly("prior_seconds", &GSR::PriorSeconds)
    .def_readonly("reconstruction_seconds", &GSR::ReconstructionSeconds)
    .def_readonly("registration_seconds", &GSR::RegistrationSeconds)
    .def_readonly("prior_psnr", &GSR::PriorPSNR)
    .def_readonly("prior_ssim", &GSR::PriorSSIM)
    .def_readonly("number_of_gaussians", &GSR::NumberOfGaussians)
    .def_readonly("projection_ssim", &GSR::ProjectionSSIM)
    .def_readonly("reconstruction_history", &GSR::ReconstructionHistory)
    .def_readonly("reconstruction_history_level_starts", &GSR::ReconstructionHistoryLevelStarts);

  m.def(
    "_register_gaussian",
    [](const PyImage &                ct,
       const PyImage &                labels,
       const py::object &             level,
       const std::vector<PyImage> &   xrays,
       const std::vector<View> &      views,
       const std::optional<PyRigid> & init,
       GSO                            options,
       const std::string &            priorFile,
       unsigned int                   threads,
       py::object                     progress) {
      // As `spinereg register-gaussian`: prior and 3D/3D target once, then the route.
      auto *    c = CheckedCT(ct);
      auto *    l = CheckedLabels(labels, c);
      const int lv = ResolveLevel(l, level);
      if (lv == 0)
        throw py::value_error("register_gaussian needs a level (the vertebra)");
      auto x = CheckedXRays(xrays, views);
      if (x.size() != 2)
        throw py::value_error("register_gaussian needs exactly two views (AP and lateral)");
      if (options.Reconstruction.PoseMeasure != "gradient" && options.Reconstruction.PoseMeasure != "intensity")
        throw py::value_error("pose_measure must be \"gradient\" or \"intensity\"");
      if (threads > 0)
        itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
      const Progress         report(progress);
      py::gil_scoped_release nogil;
      report("prior", 0.0);
      const auto prep = PrepareGaussianVertebra(c, l, lv, options, priorFile);
      options.Prior = prep.Prior;
      options.Target = prep.Target.GetPointer();
      report("register", 0.0);
      options.Progress = report.Library();
      auto result = RegisterGaussian(c, l, lv, x, views, OptionalRigid(init), options);
      report.Rethrow();
      result.PriorSeconds = prep.Seconds;
      result.PriorPSNR = prep.PriorPSNR;
      result.PriorSSIM = prep.PriorSSIM;
      report("done", 1.0);
      return result;
    },
    "ct"_a,
    "labels"_a,
    "level"_a,
    "xrays"_a,
    "views"_a,
    "init"_a,
    "options"_a,
    "prior_file"_a,
    "threads"_a,
    "progress"_a);
}
