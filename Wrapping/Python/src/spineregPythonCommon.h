/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregPythonCommon_h
#define spineregPythonCommon_h

// What the binding files of spinereg._spinereg share: the image, transform
// and progress wrappers, the NumPy conversions and the input checks. Every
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

namespace spinereg_python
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
inline const char *
PixelName<float>()
{
  return "float32";
}
template <>
inline const char *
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
          const std::optional<py::array_t<double>> & direction);

/** Reads with the library's ReadImage: 2D files as float, 3D files of
 * unsigned 8-bit pixels as uint8 (label maps), other 3D files as float;
 * `pixel` ("float32" or "uint8") and `dimension` override the choice. */
PyImage
ReadAnyImage(const std::string & fileName, const std::string & pixel, unsigned int dimension, const std::string & what);

// ---------------------------------------------------------------- transforms

/** A rigid world-to-CT pose (itk::Euler3DTransform): p_ct = T(p_world). */
struct PyRigid
{
  RigidTransformType::Pointer T;
};

PyRigid
NewRigid(const RigidTransformType * t);

py::array_t<double>
RigidMatrix(const PyRigid & r);

PyRigid
RigidFromMatrix(const py::array_t<double> & m, const std::array<double, 3> & center);

itk::Point<double, 3>
ToPoint(const std::array<double, 3> & a);

itk::Vector<double, 3>
ToVector(const std::array<double, 3> & a);

template <typename T>
std::array<double, 3>
ToArray3(const T & p)
{
  return { { p[0], p[1], p[2] } };
}

const RigidTransformType *
OptionalRigid(const std::optional<PyRigid> & r);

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
VertebraTransforms(const itk::VertebraRigidParameterization * p);

int
ResolveLevel(const LabelImageType * labels, const py::object & level);

std::vector<ProjectionImageType::ConstPointer>
CheckedXRays(const std::vector<PyImage> & images, const std::vector<itk::XRayViewGeometry> & views);

CTImageType *
CheckedCT(const PyImage & ct);

LabelImageType *
CheckedLabels(const std::optional<PyImage> & labels, const CTImageType * ct);

itk::Vector<double, 3>
BeamDirection(const std::array<double, 3> & b);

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


// The bindings, one function per part of the library, called in this order
// by PYBIND11_MODULE (spineregPython.cxx): a type is bound before the
// functions that take or return it.
void
BindImages(py::module_ & m);
void
BindTransformsAndLabels(py::module_ & m);
void
BindViewGeometry(py::module_ & m);
void
BindDRR(py::module_ & m);
void
BindPhantom(py::module_ & m);
void
BindXRayRegistration(py::module_ & m);
void
BindUltrasoundRegistration(py::module_ & m);
void
BindGaussianRegistration(py::module_ & m);
} // namespace spinereg_python

#endif
