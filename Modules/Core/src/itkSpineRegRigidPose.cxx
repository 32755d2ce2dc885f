/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegRigidPose.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include "itkSpineRegIO.h"

#include "itkTransformFactoryBase.h"
#include "itkTransformFileReader.h"
#include "vnl/algo/vnl_determinant.h"
#include "vnl/algo/vnl_svd.h"

#include <cmath>

namespace itk
{
namespace spinereg
{
namespace
{
using MatrixType = RigidTransformType::MatrixType;
using VectorType = RigidTransformType::OutputVectorType;

// The affine (A, b) of a linear transform, read off by mapping the origin and the unit vectors.
void
affineOf(const Transform<double, 3, 3> * t, MatrixType & A, VectorType & b)
{
  Point<double, 3> o;
  o.Fill(0.0);
  const auto t0 = t->TransformPoint(o);
  for (unsigned k = 0; k < 3; ++k)
  {
    Point<double, 3> e = o;
    e[k] = 1.0;
    const auto tk = t->TransformPoint(e);
    for (unsigned r = 0; r < 3; ++r)
    {
      A(r, k) = tk[r] - t0[r];
    }
  }
  for (unsigned r = 0; r < 3; ++r)
  {
    b[r] = t0[r];
  }
}
} // namespace

RigidTransformType::Pointer
MakeRigidTransform(const RigidTransformType::InputPointType & center,
                   double                                     angleX,
                   double                                     angleY,
                   double                                     angleZ,
                   double                                     tx,
                   double                                     ty,
                   double                                     tz)
{
  auto t = RigidTransformType::New();
  t->SetCenter(center);
  t->SetRotation(angleX, angleY, angleZ);
  VectorType tr;
  tr[0] = tx;
  tr[1] = ty;
  tr[2] = tz;
  t->SetTranslation(tr);
  return t;
}

RigidTransformType::Pointer
ToRigidTransform(const Transform<double, 3, 3> * transform, const RigidTransformType::InputPointType & center)
{
  if (!transform)
  {
    itkGenericExceptionMacro(<< "no transform given");
  }
  if (transform->GetTransformCategory() != TransformBaseTemplate<double>::TransformCategoryEnum::Linear)
  {
    itkGenericExceptionMacro(<< "the transform " << transform->GetNameOfClass() << " is not linear, so not rigid");
  }
  MatrixType A;
  VectorType b;
  affineOf(transform, A, b);
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      if (!std::isfinite(A(r, c)))
      {
        itkGenericExceptionMacro(<< "the transform has non-finite entries");
      }
    }
  }
  const vnl_matrix_fixed<double, 3, 3> Ann = A.GetVnlMatrix();
  const vnl_matrix_fixed<double, 3, 3> ATA = Ann.transpose() * Ann;
  double                               dev = 0.0;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      dev = std::max(dev, std::abs(ATA(r, c) - (r == c ? 1.0 : 0.0)));
    }
  }
  if (dev > 1e-6 || vnl_determinant(Ann) < 0.0)
  {
    itkGenericExceptionMacro(<< "the transform " << transform->GetNameOfClass()
                             << " is not rigid (its matrix is not a rotation; max |A^T A - I| = " << dev << ")");
  }
  // Snap to the nearest rotation (polar decomposition) to remove file rounding.
  vnl_svd<double>                svd(Ann.as_ref());
  vnl_matrix_fixed<double, 3, 3> R = svd.U() * svd.V().transpose();
  MatrixType                     Rm(R);
  auto                           out = RigidTransformType::New();
  out->SetCenter(center);
  out->SetMatrix(Rm, 1e-6);
  // y = A x + b = R (x - c) + c + t  =>  t = b + R c - c
  VectorType t;
  for (unsigned r = 0; r < 3; ++r)
  {
    t[r] = b[r] - center[r];
    for (unsigned k = 0; k < 3; ++k)
    {
      t[r] += R(r, k) * center[k];
    }
  }
  out->SetTranslation(t);
  return out;
}

RigidTransformType::Pointer
ReadRigidTransform(const std::string & fileName)
{
  if (!FileIsReadable(fileName))
  {
    itkGenericExceptionMacro(<< "cannot read transform \"" << fileName << "\": no such readable file");
  }
  TransformFactoryBase::RegisterDefaultTransforms();
  auto reader = TransformFileReaderTemplate<double>::New();
  reader->SetFileName(fileName);
  try
  {
    reader->Update();
  }
  catch (const ExceptionObject & e)
  {
    itkGenericExceptionMacro(<< "cannot read transform \"" << fileName << "\": " << e.GetDescription());
  }
  const auto * list = reader->GetTransformList();
  if (!list || list->empty())
  {
    itkGenericExceptionMacro(<< "transform file \"" << fileName << "\" holds no transform");
  }
  // ITK's text reader takes a short or non-finite parameter list as it comes:
  // count and check the numbers of every "Parameters:" line against the transform read.
  {
    std::ifstream       in(fileName);
    std::string         line;
    std::vector<size_t> counts;
    while (std::getline(in, line))
    {
      const bool fixed = line.rfind("FixedParameters:", 0) == 0;
      if (!fixed && line.rfind("Parameters:", 0) != 0)
      {
        continue;
      }
      std::istringstream values(line.substr(line.find(':') + 1));
      std::string        token;
      size_t             n = 0;
      while (values >> token)
      {
        char *       end = nullptr;
        const double v = std::strtod(token.c_str(), &end);
        if (end == token.c_str() || *end != '\0' || !std::isfinite(v))
        {
          itkGenericExceptionMacro(<< "transform file \"" << fileName << "\": \"" << token
                                   << "\" is not a finite number (" << (fixed ? "FixedParameters" : "Parameters")
                                   << ")");
        }
        ++n;
      }
      if (!fixed)
      {
        counts.push_back(n);
      }
    }
    size_t k = 0;
    for (const auto & t : *list)
    {
      // A fresh instance: the one read has as many parameters as the file gave.
      const LightObject::Pointer another = t->CreateAnother();
      const auto *               fresh = dynamic_cast<const TransformBaseTemplate<double> *>(another.GetPointer());
      if (fresh && k < counts.size() && counts[k] != fresh->GetNumberOfParameters())
      {
        itkGenericExceptionMacro(<< "transform file \"" << fileName << "\": a " << t->GetNameOfClass() << " has "
                                 << fresh->GetNumberOfParameters() << " parameters, the file gives " << counts[k]);
      }
      ++k;
    }
  }
  // A file with several transforms is read as ITK does for a composite: the
  // first listed is applied last.
  auto                                         composite = Transform<double, 3, 3>::Pointer();
  std::vector<const Transform<double, 3, 3> *> parts;
  RigidTransformType::InputPointType           center;
  center.Fill(0.0);
  bool haveCenter = false;
  for (const auto & t : *list)
  {
    const auto * t3 = dynamic_cast<const Transform<double, 3, 3> *>(t.GetPointer());
    if (!t3)
    {
      itkGenericExceptionMacro(<< "transform file \"" << fileName << "\" holds a " << t->GetNameOfClass()
                               << ", not a 3D transform");
    }
    parts.push_back(t3);
    if (!haveCenter)
    {
      if (const auto * mo = dynamic_cast<const MatrixOffsetTransformBase<double, 3, 3> *>(t3))
      {
        center = mo->GetCenter();
        haveCenter = true;
      }
    }
  }
  try
  {
    if (parts.size() == 1)
    {
      return ToRigidTransform(parts[0], center);
    }
    // Compose: the affine of the chain applied last-listed first.
    MatrixType A;
    A.SetIdentity();
    VectorType b;
    b.Fill(0.0);
    for (auto it = parts.rbegin(); it != parts.rend(); ++it)
    {
      auto r = ToRigidTransform(*it, center);
      A = r->GetMatrix() * A;
      b = r->GetMatrix() * b + r->GetOffset();
    }
    auto chain = RigidTransformType::New();
    chain->SetMatrix(A, 1e-6);
    chain->SetOffset(b);
    return ToRigidTransform(chain, center);
  }
  catch (const ExceptionObject & e)
  {
    itkGenericExceptionMacro(<< "transform file \"" << fileName << "\": " << e.GetDescription());
  }
}

RigidTransformType::Pointer
ComposeRigid(const RigidTransformType * a, const RigidTransformType * b)
{
  auto out = RigidTransformType::New();
  out->SetCenter(b->GetCenter());
  const MatrixType R = a->GetMatrix() * b->GetMatrix();
  out->SetMatrix(R, 1e-6);
  const VectorType off = a->GetMatrix() * b->GetOffset() + a->GetOffset();
  out->SetOffset(off);
  return out;
}

RigidTransformType::Pointer
InvertRigid(const RigidTransformType * t)
{
  auto out = RigidTransformType::New();
  if (!t->GetInverse(out))
  {
    itkGenericExceptionMacro(<< "rigid transform is not invertible");
  }
  return out;
}

RigidPoseError
ComputeRigidPoseError(const RigidTransformType *                 estimate,
                      const RigidTransformType *                 truth,
                      const RigidTransformType::InputPointType & reference)
{
  RigidPoseError e;
  e.TranslationMM = (estimate->TransformPoint(reference) - truth->TransformPoint(reference)).GetNorm();
  const vnl_matrix_fixed<double, 3, 3> D =
    estimate->GetMatrix().GetVnlMatrix() * truth->GetMatrix().GetVnlMatrix().transpose();
  const double c = std::max(-1.0, std::min(1.0, 0.5 * (D(0, 0) + D(1, 1) + D(2, 2) - 1.0)));
  e.RotationDegrees = std::acos(c) * 180.0 / M_PI;
  return e;
}

double
ComputeTargetRegistrationError(const Transform<double, 3, 3> * estimate,
                               const Transform<double, 3, 3> * truth,
                               const PointListType &           points)
{
  if (points.empty())
  {
    itkGenericExceptionMacro(<< "target registration error needs at least one target point");
  }
  double sum = 0.0;
  for (const auto & p : points)
  {
    sum += (estimate->TransformPoint(p) - truth->TransformPoint(p)).GetSquaredNorm();
  }
  return std::sqrt(sum / points.size());
}

PointListType
BoxCorners(const Point<double, 3> & lower, const Point<double, 3> & upper)
{
  PointListType corners;
  for (unsigned k = 0; k < 8; ++k)
  {
    Point<double, 3> p;
    p[0] = (k & 1) ? upper[0] : lower[0];
    p[1] = (k & 2) ? upper[1] : lower[1];
    p[2] = (k & 4) ? upper[2] : lower[2];
    corners.push_back(p);
  }
  return corners;
}

} // namespace spinereg
} // namespace itk
