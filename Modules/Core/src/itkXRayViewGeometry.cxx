/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkXRayViewGeometry.h"
#include "itkSpineRegIO.h"

#include "itkMacro.h"
#include "vnl/algo/vnl_determinant.h"
#include "vnl/vnl_inverse.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#define SPINEREG_VIEW_FAIL(x) itkGenericExceptionMacro(<< "XRayViewGeometry: " << x)

namespace itk
{
namespace
{
constexpr double unitTolerance = 1e-6;

bool
finite3(const double * p)
{
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

XRayViewGeometry::VectorType
cross(const XRayViewGeometry::VectorType & a, const XRayViewGeometry::VectorType & b)
{
  XRayViewGeometry::VectorType c;
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
  return c;
}

} // namespace

XRayViewGeometry::XRayViewGeometry(const PointType &   source,
                                   const PointType &   detectorOrigin,
                                   const VectorType &  u,
                                   const VectorType &  v,
                                   const SpacingType & spacing,
                                   const SizeType &    size,
                                   IntensityType       intensity)
  : m_Source(source)
  , m_DetectorOrigin(detectorOrigin)
  , m_U(u)
  , m_V(v)
  , m_Spacing(spacing)
  , m_Size(size)
  , m_Intensity(intensity)
{
  this->Validate();
  this->UpdateDerived();
}

void
XRayViewGeometry::Validate() const
{
  if (!finite3(m_Source.GetDataPointer()))
  {
    SPINEREG_VIEW_FAIL("the source position is not finite");
  }
  if (!finite3(m_DetectorOrigin.GetDataPointer()))
  {
    SPINEREG_VIEW_FAIL("the detector origin is not finite");
  }
  if (!finite3(m_U.GetDataPointer()) || !finite3(m_V.GetDataPointer()))
  {
    SPINEREG_VIEW_FAIL("the detector axes u and v must be finite");
  }
  if (!std::isfinite(m_Spacing[0]) || !std::isfinite(m_Spacing[1]))
  {
    SPINEREG_VIEW_FAIL("the detector spacing is not finite");
  }
  if (std::abs(m_U.GetNorm() - 1.0) > unitTolerance)
  {
    SPINEREG_VIEW_FAIL("the detector axis u must be a unit vector (its length is " << m_U.GetNorm() << ")");
  }
  if (std::abs(m_V.GetNorm() - 1.0) > unitTolerance)
  {
    SPINEREG_VIEW_FAIL("the detector axis v must be a unit vector (its length is " << m_V.GetNorm() << ")");
  }
  if (cross(m_U, m_V).GetNorm() < 1e-6)
  {
    SPINEREG_VIEW_FAIL("the detector axes u and v are parallel");
  }
  if (!(m_Spacing[0] > 0.0) || !(m_Spacing[1] > 0.0))
  {
    SPINEREG_VIEW_FAIL("the detector spacing must be positive (got " << m_Spacing[0] << ", " << m_Spacing[1] << ")");
  }
  if (m_Size[0] == 0 || m_Size[1] == 0)
  {
    SPINEREG_VIEW_FAIL("the detector size must be at least 1 x 1 (got " << m_Size[0] << " x " << m_Size[1] << ")");
  }
  VectorType n = cross(m_U, m_V);
  n.Normalize();
  const double distance = (m_DetectorOrigin - m_Source) * n;
  if (std::abs(distance) < 1e-6)
  {
    SPINEREG_VIEW_FAIL("the source lies on the detector plane");
  }
}

bool
XRayViewGeometry::IsValid() const noexcept
{
  try
  {
    this->Validate();
  }
  catch (...)
  {
    return false;
  }
  return true;
}

void
XRayViewGeometry::UpdateDerived()
{
  Matrix3Type      B;
  const VectorType w = m_DetectorOrigin - m_Source;
  for (unsigned r = 0; r < 3; ++r)
  {
    B(r, 0) = m_Spacing[0] * m_U[r];
    B(r, 1) = m_Spacing[1] * m_V[r];
    B(r, 2) = w[r];
  }
  m_BInverse = vnl_inverse(B);
  m_Normal = cross(m_U, m_V);
  m_Normal.Normalize();
  if (w * m_Normal < 0.0)
  {
    m_Normal = -m_Normal;
  }
}

XRayViewGeometry::VectorType
XRayViewGeometry::GetDetectorNormal() const
{
  return m_Normal;
}

double
XRayViewGeometry::GetSourceToDetectorDistance() const
{
  return (m_DetectorOrigin - m_Source) * m_Normal;
}

std::array<double, 2>
XRayViewGeometry::GetPrincipalPoint() const
{
  PointType             foot = m_Source + m_Normal * this->GetSourceToDetectorDistance();
  std::array<double, 2> ij{ { 0.0, 0.0 } };
  this->Project(foot, ij[0], ij[1]);
  return ij;
}

XRayViewGeometry::PointType
XRayViewGeometry::GetDetectorCenter() const
{
  return this->GetDetectorPoint(0.5 * (m_Size[0] - 1.0), 0.5 * (m_Size[1] - 1.0));
}

XRayViewGeometry::PointType
XRayViewGeometry::GetDetectorPoint(double i, double j) const
{
  return m_DetectorOrigin + m_U * (i * m_Spacing[0]) + m_V * (j * m_Spacing[1]);
}

void
XRayViewGeometry::GetRay(double i, double j, PointType & start, VectorType & direction) const
{
  start = m_Source;
  direction = this->GetDetectorPoint(i, j) - m_Source;
}

bool
XRayViewGeometry::Project(const PointType & x, double & i, double & j, double * lambda) const
{
  const VectorType d = x - m_Source;
  double           h[3];
  for (unsigned r = 0; r < 3; ++r)
  {
    h[r] = m_BInverse(r, 0) * d[0] + m_BInverse(r, 1) * d[1] + m_BInverse(r, 2) * d[2];
  }
  if (!(h[2] > 1e-12))
  {
    return false;
  }
  i = h[0] / h[2];
  j = h[1] / h[2];
  if (lambda)
  {
    *lambda = h[2];
  }
  return true;
}

bool
XRayViewGeometry::IsInside(double i, double j) const
{
  return i >= -0.5 && j >= -0.5 && i <= m_Size[0] - 0.5 && j <= m_Size[1] - 0.5;
}

XRayViewGeometry::ProjectionMatrixType
XRayViewGeometry::GetProjectionMatrix() const
{
  ProjectionMatrixType P;
  for (unsigned r = 0; r < 3; ++r)
  {
    double t = 0.0;
    for (unsigned c = 0; c < 3; ++c)
    {
      P(r, c) = m_BInverse(r, c);
      t -= m_BInverse(r, c) * m_Source[c];
    }
    P(r, 3) = t;
  }
  return P;
}

XRayViewGeometry
XRayViewGeometry::FromCArm(const CArmParameters & p)
{
  const double sad = p.SourceToIsocenterDistance;
  const double sid = p.SourceToDetectorDistance;
  if (!std::isfinite(sad) || !std::isfinite(sid) || !(sad > 0.0) || !(sid > sad))
  {
    SPINEREG_VIEW_FAIL("C-arm distances must be finite with 0 < source-isocentre (" << sad << ") < source-detector ("
                                                                                    << sid << ")");
  }
  if (!std::isfinite(p.GantryAngleDegrees) || !std::isfinite(p.CranioCaudalAngleDegrees))
  {
    SPINEREG_VIEW_FAIL("C-arm angles must be finite");
  }
  const double th = p.GantryAngleDegrees * M_PI / 180.0;
  const double ph = p.CranioCaudalAngleDegrees * M_PI / 180.0;
  // R = Rz(theta) Rx(phi) applied to the angle-0 frame: a0 = (0,-1,0)
  // (isocentre to source), u0 = (1,0,0), v0 = (0,0,-1).
  auto rot = [th, ph](const VectorType & q) {
    // Rx(phi)
    VectorType r;
    r[0] = q[0];
    r[1] = std::cos(ph) * q[1] - std::sin(ph) * q[2];
    r[2] = std::sin(ph) * q[1] + std::cos(ph) * q[2];
    VectorType s;
    s[0] = std::cos(th) * r[0] - std::sin(th) * r[1];
    s[1] = std::sin(th) * r[0] + std::cos(th) * r[1];
    s[2] = r[2];
    return s;
  };
  VectorType a0, u0, v0;
  a0[0] = 0;
  a0[1] = -1;
  a0[2] = 0;
  u0[0] = 1;
  u0[1] = 0;
  u0[2] = 0;
  v0[0] = 0;
  v0[1] = 0;
  v0[2] = -1;
  const VectorType a = rot(a0);
  const VectorType u = rot(u0);
  const VectorType v = rot(v0);
  const PointType  source = p.Isocenter + a * sad;
  const PointType  principal = p.Isocenter - a * (sid - sad);
  const PointType  center = principal - u * p.PrincipalPointOffset[0] - v * p.PrincipalPointOffset[1];
  const PointType  origin = center - u * (0.5 * (p.DetectorSize[0] - 1.0) * p.DetectorSpacing[0]) -
                           v * (0.5 * (p.DetectorSize[1] - 1.0) * p.DetectorSpacing[1]);
  return XRayViewGeometry(source, origin, u, v, p.DetectorSpacing, p.DetectorSize);
}

XRayViewGeometry
XRayViewGeometry::FromProjectionMatrix(const ProjectionMatrixType & P,
                                       const SpacingType &          spacing,
                                       const SizeType &             size)
{
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 4; ++c)
    {
      if (!std::isfinite(P(r, c)))
      {
        SPINEREG_VIEW_FAIL("the projection matrix has a non-finite entry");
      }
    }
  }
  if (!(spacing[0] > 0.0) || !(spacing[1] > 0.0))
  {
    SPINEREG_VIEW_FAIL("the detector spacing must be positive");
  }
  Matrix3Type M;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      M(r, c) = P(r, c);
    }
  }
  const double det = vnl_determinant(M);
  double       scale = 0.0;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      scale = std::max(scale, std::abs(M(r, c)));
    }
  }
  if (!(std::abs(det) > 1e-12 * scale * scale * scale))
  {
    SPINEREG_VIEW_FAIL("the left 3x3 block of the projection matrix is singular (not a pinhole projection)");
  }
  const Matrix3Type Minv = vnl_inverse(M);
  PointType         source;
  for (unsigned r = 0; r < 3; ++r)
  {
    source[r] = -(Minv(r, 0) * P(0, 3) + Minv(r, 1) * P(1, 3) + Minv(r, 2) * P(2, 3));
  }
  VectorType c0, c1, c2;
  for (unsigned r = 0; r < 3; ++r)
  {
    c0[r] = Minv(r, 0);
    c1[r] = Minv(r, 1);
    c2[r] = Minv(r, 2);
  }
  const double k = spacing[0] / c0.GetNorm();
  const double sv = k * c1.GetNorm();
  if (std::abs(sv - spacing[1]) > 1e-3 * spacing[1])
  {
    SPINEREG_VIEW_FAIL("the projection matrix implies a v spacing of " << sv << " mm when u has " << spacing[0]
                                                                       << " mm; it does not match the given spacing "
                                                                       << spacing[1]);
  }
  VectorType u = c0 * k;
  VectorType v = c1 * k;
  u.Normalize();
  v.Normalize();
  const PointType origin = source + c2 * k;
  return XRayViewGeometry(source, origin, u, v, spacing, size);
}

XRayViewGeometry
XRayViewGeometry::FromIntrinsics(const Matrix3Type &       K,
                                 const Matrix3Type &       R,
                                 const Vector<double, 3> & t,
                                 const SpacingType &       spacing,
                                 const SizeType &          size)
{
  ProjectionMatrixType Rt;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      Rt(r, c) = R(r, c);
    }
    Rt(r, 3) = t[r];
  }
  return FromProjectionMatrix(K * Rt, spacing, size);
}

XRayViewGeometry
XRayViewGeometry::Transformed(const Matrix3Type & R, const Vector<double, 3> & t) const
{
  auto applyPoint = [&](const PointType & p) {
    PointType q;
    for (unsigned r = 0; r < 3; ++r)
    {
      q[r] = R(r, 0) * p[0] + R(r, 1) * p[1] + R(r, 2) * p[2] + t[r];
    }
    return q;
  };
  auto applyVector = [&](const VectorType & p) {
    VectorType q;
    for (unsigned r = 0; r < 3; ++r)
    {
      q[r] = R(r, 0) * p[0] + R(r, 1) * p[1] + R(r, 2) * p[2];
    }
    return q;
  };
  return XRayViewGeometry(applyPoint(m_Source),
                          applyPoint(m_DetectorOrigin),
                          applyVector(m_U),
                          applyVector(m_V),
                          m_Spacing,
                          m_Size,
                          m_Intensity);
}

XRayViewGeometry::ImageType::Pointer
XRayViewGeometry::AllocateImage() const
{
  this->Validate();
  auto                  image = ImageType::New();
  ImageType::RegionType region;
  region.SetSize(m_Size);
  image->SetRegions(region);
  ImageType::SpacingType sp;
  sp[0] = m_Spacing[0];
  sp[1] = m_Spacing[1];
  image->SetSpacing(sp);
  image->Allocate(true);
  return image;
}

void
XRayViewGeometry::CheckImageMatches(const ImageBase<2> * image, const std::string & what) const
{
  if (!image)
  {
    SPINEREG_VIEW_FAIL(what << " is null");
  }
  const auto size = image->GetLargestPossibleRegion().GetSize();
  if (size != m_Size)
  {
    SPINEREG_VIEW_FAIL(what << " has size " << size[0] << " x " << size[1] << " but its view says " << m_Size[0]
                            << " x " << m_Size[1]);
  }
  const auto sp = image->GetSpacing();
  for (unsigned d = 0; d < 2; ++d)
  {
    if (std::abs(sp[d] - m_Spacing[d]) > 1e-6 * m_Spacing[d])
    {
      SPINEREG_VIEW_FAIL(what << " has pixel spacing " << sp[0] << " x " << sp[1] << " but its view says "
                              << m_Spacing[0] << " x " << m_Spacing[1]);
    }
  }
}

// ---------------------------------------------------------------- JSON

namespace
{
using json = nlohmann::json;

template <typename T>
T
vec3(const json & j, const char * key, const std::string & where)
{
  if (!j.contains(key))
  {
    SPINEREG_VIEW_FAIL(where << ": missing \"" << key << "\"");
  }
  const json & a = j.at(key);
  if (!a.is_array() || a.size() != 3)
  {
    SPINEREG_VIEW_FAIL(where << ": \"" << key << "\" must be an array of 3 numbers");
  }
  T out;
  for (unsigned i = 0; i < 3; ++i)
  {
    if (!a[i].is_number())
    {
      SPINEREG_VIEW_FAIL(where << ": \"" << key << "\" must be an array of 3 numbers");
    }
    out[i] = a[i].get<double>();
  }
  return out;
}
} // namespace

XRayViewGeometry
XRayViewGeometry::FromJSONString(const std::string & text, const std::string & where)
{
  json j;
  try
  {
    j = json::parse(text);
  }
  catch (const std::exception & e)
  {
    SPINEREG_VIEW_FAIL(where << ": not valid JSON (" << e.what() << ")");
  }
  if (!j.is_object() || !j.contains("detector") || !j.at("detector").is_object())
  {
    SPINEREG_VIEW_FAIL(where << ": expected an object with \"source\" and \"detector\"");
  }
  const json & d = j.at("detector");
  const auto   source = vec3<PointType>(j, "source", where);
  const auto   origin = vec3<PointType>(d, "origin", where);
  const auto   u = vec3<VectorType>(d, "u", where);
  const auto   v = vec3<VectorType>(d, "v", where);
  SpacingType  spacing;
  SizeType     size;
  if (!d.contains("spacing") || !d.at("spacing").is_array() || d.at("spacing").size() != 2 ||
      !d.at("spacing")[0].is_number() || !d.at("spacing")[1].is_number())
  {
    SPINEREG_VIEW_FAIL(where << ": \"detector.spacing\" must be an array of 2 numbers");
  }
  if (!d.contains("size") || !d.at("size").is_array() || d.at("size").size() != 2 ||
      !d.at("size")[0].is_number_integer() || !d.at("size")[1].is_number_integer())
  {
    SPINEREG_VIEW_FAIL(where << ": \"detector.size\" must be an array of 2 integers");
  }
  for (unsigned i = 0; i < 2; ++i)
  {
    spacing[i] = d.at("spacing")[i].get<double>();
    const long long n = d.at("size")[i].get<long long>();
    if (n <= 0 || n > (1LL << 20))
    {
      SPINEREG_VIEW_FAIL(where << ": \"detector.size\" entries must be between 1 and 2^20");
    }
    size[i] = static_cast<SizeValueType>(n);
  }
  IntensityType intensity = IntensityType::LineIntegral;
  if (j.contains("intensity"))
  {
    if (!j.at("intensity").is_string())
    {
      SPINEREG_VIEW_FAIL(where << ": \"intensity\" must be \"line-integral\" or \"raw\"");
    }
    const std::string s = j.at("intensity").get<std::string>();
    if (s == "line-integral")
    {
      intensity = IntensityType::LineIntegral;
    }
    else if (s == "raw")
    {
      intensity = IntensityType::Raw;
    }
    else
    {
      SPINEREG_VIEW_FAIL(where << ": \"intensity\" must be \"line-integral\" or \"raw\", not \"" << s << "\"");
    }
  }
  try
  {
    return XRayViewGeometry(source, origin, u, v, spacing, size, intensity);
  }
  catch (const ExceptionObject & e)
  {
    SPINEREG_VIEW_FAIL(where << ": " << e.GetDescription());
  }
}

XRayViewGeometry
XRayViewGeometry::ReadJSON(const std::string & fileName)
{
  std::ifstream in(fileName);
  if (!in)
  {
    SPINEREG_VIEW_FAIL("cannot read view file \"" << fileName << "\"");
  }
  std::stringstream ss;
  ss << in.rdbuf();
  return FromJSONString(ss.str(), fileName);
}

std::string
XRayViewGeometry::ToJSONString() const
{
  this->Validate();
  auto arr3 = [](const double * p) { return json::array({ p[0], p[1], p[2] }); };
  json j;
  j["source"] = arr3(m_Source.GetDataPointer());
  j["detector"]["origin"] = arr3(m_DetectorOrigin.GetDataPointer());
  j["detector"]["u"] = arr3(m_U.GetDataPointer());
  j["detector"]["v"] = arr3(m_V.GetDataPointer());
  j["detector"]["spacing"] = json::array({ m_Spacing[0], m_Spacing[1] });
  j["detector"]["size"] = json::array({ m_Size[0], m_Size[1] });
  j["intensity"] = (m_Intensity == IntensityType::Raw) ? "raw" : "line-integral";
  return j.dump(2) + "\n";
}

void
XRayViewGeometry::WriteJSON(const std::string & fileName) const
{
  spinereg::WriteTextFileAtomic(fileName, this->ToJSONString());
}

void
XRayViewGeometry::Print(std::ostream & os, Indent indent) const
{
  os << indent << "Source: " << m_Source << "\n"
     << indent << "DetectorOrigin: " << m_DetectorOrigin << "\n"
     << indent << "U: " << m_U << "\n"
     << indent << "V: " << m_V << "\n"
     << indent << "Spacing: " << m_Spacing << "\n"
     << indent << "Size: " << m_Size << "\n"
     << indent << "Intensity: " << (m_Intensity == IntensityType::Raw ? "raw" : "line-integral") << "\n";
}

std::ostream &
operator<<(std::ostream & os, const XRayViewGeometry & view)
{
  view.Print(os);
  return os;
}

} // namespace itk
