/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianSet.h"
#include "itkRadiativeGaussianKernels.h"
#include "itkSpineRegIO.h"

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

namespace itk
{
void
RadiativeGaussianSet::AddGaussian(const Gaussian & g)
{
  m_Parameters.push_back(g.Density);
  for (double c : g.Center)
  {
    m_Parameters.push_back(c);
  }
  for (double c : g.Quaternion)
  {
    m_Parameters.push_back(c);
  }
  for (double c : g.LogScale)
  {
    m_Parameters.push_back(c);
  }
}

RadiativeGaussianSet::Gaussian
RadiativeGaussianSet::GetGaussian(unsigned int i) const
{
  if (i >= this->GetNumberOfGaussians())
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian index " << i
                             << " out of range (N = " << this->GetNumberOfGaussians() << ")");
  }
  const double * p = this->GetGaussianParameters(i);
  Gaussian       g;
  g.Density = p[0];
  for (int k = 0; k < 3; ++k)
  {
    g.Center[k] = p[1 + k];
    g.LogScale[k] = p[8 + k];
  }
  for (int k = 0; k < 4; ++k)
  {
    g.Quaternion[k] = p[4 + k];
  }
  return g;
}

void
RadiativeGaussianSet::SetGaussian(unsigned int i, const Gaussian & g)
{
  if (i >= this->GetNumberOfGaussians())
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian index " << i
                             << " out of range (N = " << this->GetNumberOfGaussians() << ")");
  }
  double * p = this->GetGaussianParameters(i);
  p[0] = g.Density;
  for (int k = 0; k < 3; ++k)
  {
    p[1 + k] = g.Center[k];
    p[8 + k] = g.LogScale[k];
  }
  for (int k = 0; k < 4; ++k)
  {
    p[4 + k] = g.Quaternion[k];
  }
}

void
RadiativeGaussianSet::SetParameters(const std::vector<double> & parameters)
{
  if (parameters.size() % ParametersPerGaussian != 0)
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet: " << parameters.size()
                             << " parameters is not a multiple of 11 (density, centre, quaternion, log-scales)");
  }
  m_Parameters = parameters;
}

void
RadiativeGaussianSet::Validate() const
{
  const unsigned int n = this->GetNumberOfGaussians();
  const double       minLog = std::log(GetMinimumScale());
  const double       maxLog = std::log(GetMaximumScale());
  for (unsigned int i = 0; i < n; ++i)
  {
    const double * p = this->GetGaussianParameters(i);
    for (unsigned int k = 0; k < ParametersPerGaussian; ++k)
    {
      if (!std::isfinite(p[k]))
      {
        itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian " << i << " has a non-finite parameter " << k);
      }
    }
    if (p[0] < 0.0)
    {
      itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian " << i << " has a negative density " << p[0]);
    }
    const double qn = std::sqrt(p[4] * p[4] + p[5] * p[5] + p[6] * p[6] + p[7] * p[7]);
    if (!(qn > 1e-8))
    {
      itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian " << i
                               << " has a zero quaternion (no rotation can be derived)");
    }
    double lo = p[8], hi = p[8];
    for (int k = 0; k < 3; ++k)
    {
      lo = std::min(lo, p[8 + k]);
      hi = std::max(hi, p[8 + k]);
      if (p[8 + k] < minLog || p[8 + k] > maxLog)
      {
        itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian " << i << " has a degenerate covariance: scale "
                                 << std::exp(p[8 + k]) << " mm along axis " << k << " is outside [" << GetMinimumScale()
                                 << ", " << GetMaximumScale() << "] mm");
      }
    }
    if (hi - lo > std::log(1e4))
    {
      itkGenericExceptionMacro(<< "RadiativeGaussianSet: Gaussian " << i << " has a degenerate covariance: anisotropy "
                               << std::exp(hi - lo) << " > 1e4");
    }
  }
}

void
RadiativeGaussianSet::NormalizeQuaternions()
{
  const unsigned int n = this->GetNumberOfGaussians();
  for (unsigned int i = 0; i < n; ++i)
  {
    double *     p = this->GetGaussianParameters(i);
    const double qn = std::sqrt(p[4] * p[4] + p[5] * p[5] + p[6] * p[6] + p[7] * p[7]);
    if (qn > 0.0)
    {
      const double s = (p[4] < 0.0 ? -1.0 : 1.0) / qn;
      for (int k = 4; k < 8; ++k)
      {
        p[k] *= s;
      }
    }
  }
}

RadiativeGaussianSet
RadiativeGaussianSet::Transformed(const spinereg::RigidTransformType * transform) const
{
  if (!transform)
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet::Transformed: null transform");
  }
  radgs::Mat3 R;
  radgs::Vec3 t;
  for (int r = 0; r < 3; ++r)
  {
    for (int c = 0; c < 3; ++c)
    {
      R(r, c) = transform->GetMatrix()[r][c];
    }
    t[r] = transform->GetOffset()[r];
  }
  if ((R.transpose() * R - radgs::Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
      std::abs(R.determinant() - 1) > 1e-6)
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet::Transformed: the transform is not a rotation plus translation");
  }
  const Eigen::Quaterniond qR(R);
  RadiativeGaussianSet     out(*this);
  const unsigned int       n = this->GetNumberOfGaussians();
  for (unsigned int i = 0; i < n; ++i)
  {
    double *                 p = out.GetGaussianParameters(i);
    const radgs::Vec3        c(p[1], p[2], p[3]);
    const radgs::Vec3        c2 = R * c + t;
    const Eigen::Quaterniond q(p[4], p[5], p[6], p[7]);
    const Eigen::Quaterniond q2 = qR * q;
    p[1] = c2[0];
    p[2] = c2[1];
    p[3] = c2[2];
    p[4] = q2.w();
    p[5] = q2.x();
    p[6] = q2.y();
    p[7] = q2.z();
  }
  return out;
}

void
RadiativeGaussianSet::ComputeBoundingBox(double k, std::array<double, 3> & lower, std::array<double, 3> & upper) const
{
  const unsigned int n = this->GetNumberOfGaussians();
  if (n == 0)
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet::ComputeBoundingBox: the set is empty");
  }
  lower.fill(std::numeric_limits<double>::infinity());
  upper.fill(-std::numeric_limits<double>::infinity());
  for (unsigned int i = 0; i < n; ++i)
  {
    const double *    p = this->GetGaussianParameters(i);
    const radgs::Mat3 S = radgs::Covariance(radgs::QuaternionToRotation(radgs::Vec4(p[4], p[5], p[6], p[7])),
                                            radgs::Vec3(p[8], p[9], p[10]));
    for (int d = 0; d < 3; ++d)
    {
      const double h = k * std::sqrt(S(d, d));
      lower[d] = std::min(lower[d], p[1 + d] - h);
      upper[d] = std::max(upper[d], p[1 + d] + h);
    }
  }
}

std::array<double, 3>
RadiativeGaussianSet::ComputeCentroid() const
{
  std::array<double, 3> c{ { 0.0, 0.0, 0.0 } };
  double                wsum = 0.0;
  const unsigned int    n = this->GetNumberOfGaussians();
  for (unsigned int i = 0; i < n; ++i)
  {
    const double * p = this->GetGaussianParameters(i);
    const double   w = std::abs(p[0]) * std::exp(p[8] + p[9] + p[10]);
    for (int d = 0; d < 3; ++d)
    {
      c[d] += w * p[1 + d];
    }
    wsum += w;
  }
  if (!(wsum > 0.0))
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianSet::ComputeCentroid: the set is empty or has zero mass");
  }
  for (int d = 0; d < 3; ++d)
  {
    c[d] /= wsum;
  }
  return c;
}

double
RadiativeGaussianSet::Evaluate(const std::array<double, 3> & x) const
{
  double             v = 0.0;
  const unsigned int n = this->GetNumberOfGaussians();
  for (unsigned int i = 0; i < n; ++i)
  {
    const double *    p = this->GetGaussianParameters(i);
    const radgs::Mat3 M = radgs::InverseCovariance(radgs::QuaternionToRotation(radgs::Vec4(p[4], p[5], p[6], p[7])),
                                                   radgs::Vec3(p[8], p[9], p[10]));
    const radgs::Vec3 d(x[0] - p[1], x[1] - p[2], x[2] - p[3]);
    v += p[0] * std::exp(-0.5 * d.dot(M * d));
  }
  return v;
}

std::string
RadiativeGaussianSet::ToString() const
{
  std::ostringstream os;
  os << "spinereg-radgs 1\n";
  os << "count " << this->GetNumberOfGaussians() << "\n";
  os << "# density cx cy cz qw qx qy qz log_sx log_sy log_sz\n";
  os << std::setprecision(17);
  const unsigned int n = this->GetNumberOfGaussians();
  for (unsigned int i = 0; i < n; ++i)
  {
    const double * p = this->GetGaussianParameters(i);
    for (unsigned int k = 0; k < ParametersPerGaussian; ++k)
    {
      os << (k ? " " : "") << p[k];
    }
    os << "\n";
  }
  return os.str();
}

void
RadiativeGaussianSet::Write(const std::string & fileName) const
{
  this->Validate();
  spinereg::WriteTextFileAtomic(fileName, this->ToString());
}

namespace
{
bool
NextContentLine(std::istream & is, std::string & line, int & lineNo)
{
  while (std::getline(is, line))
  {
    ++lineNo;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#')
    {
      continue;
    }
    return true;
  }
  return false;
}
} // namespace

RadiativeGaussianSet
RadiativeGaussianSet::FromStream(std::istream & is, const std::string & where)
{
  std::string line;
  int         lineNo = 0;
  if (!std::getline(is, line))
  {
    itkGenericExceptionMacro(<< where << ": empty Gaussian set file");
  }
  ++lineNo;
  {
    std::istringstream hs(line);
    std::string        magic;
    int                version = 0;
    hs >> magic >> version;
    if (magic != "spinereg-radgs" || version != 1)
    {
      itkGenericExceptionMacro(<< where << ": not a Gaussian set file (first line must be \"spinereg-radgs 1\")");
    }
  }
  if (!NextContentLine(is, line, lineNo))
  {
    itkGenericExceptionMacro(<< where << ": missing \"count N\" line");
  }
  long long count = -1;
  {
    std::istringstream cs(line);
    std::string        key;
    cs >> key >> count;
    if (key != "count" || cs.fail() || count < 0)
    {
      itkGenericExceptionMacro(<< where << ":" << lineNo << ": expected \"count N\"");
    }
  }
  RadiativeGaussianSet set;
  set.m_Parameters.reserve(static_cast<size_t>(count) * ParametersPerGaussian);
  for (long long i = 0; i < count; ++i)
  {
    if (!NextContentLine(is, line, lineNo))
    {
      itkGenericExceptionMacro(<< where << ": file ends after " << i << " of " << count << " Gaussians");
    }
    std::istringstream ls(line);
    for (unsigned int k = 0; k < ParametersPerGaussian; ++k)
    {
      std::string tok;
      if (!(ls >> tok))
      {
        itkGenericExceptionMacro(<< where << ":" << lineNo << ": expected 11 numbers, got " << k);
      }
      char * end = nullptr;
      double v = std::strtod(tok.c_str(), &end);
      if (end == tok.c_str() || *end != '\0')
      {
        itkGenericExceptionMacro(<< where << ":" << lineNo << ": \"" << tok << "\" is not a number");
      }
      set.m_Parameters.push_back(v);
    }
    std::string extra;
    if (ls >> extra)
    {
      itkGenericExceptionMacro(<< where << ":" << lineNo << ": more than 11 numbers on a line");
    }
  }
  if (NextContentLine(is, line, lineNo))
  {
    itkGenericExceptionMacro(<< where << ":" << lineNo << ": more Gaussians than the count " << count);
  }
  try
  {
    set.Validate();
  }
  catch (const ExceptionObject & e)
  {
    itkGenericExceptionMacro(<< where << ": " << e.GetDescription());
  }
  return set;
}

RadiativeGaussianSet
RadiativeGaussianSet::Read(const std::string & fileName)
{
  std::ifstream is(fileName);
  if (!is)
  {
    itkGenericExceptionMacro(<< "cannot read Gaussian set \"" << fileName << "\": no such readable file");
  }
  return FromStream(is, fileName);
}

std::ostream &
operator<<(std::ostream & os, const RadiativeGaussianSet & set)
{
  return os << "RadiativeGaussianSet (" << set.GetNumberOfGaussians() << " Gaussians)";
}

} // namespace itk
