/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "spineregPythonCommon.h"

namespace spinereg_python
{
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

const RigidTransformType *
OptionalRigid(const std::optional<PyRigid> & r)
{
  return r ? r->T.GetPointer() : nullptr;
}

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

} // namespace spinereg_python
