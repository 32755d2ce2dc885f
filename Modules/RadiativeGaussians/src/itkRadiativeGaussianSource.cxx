/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianSource.h"
#include "itkRadiativeGaussianKernels.h"
#include "itkMultiThreaderBase.h"

#include <algorithm>
#include <cmath>

namespace itk
{
namespace
{
using radgs::Mat3;
using radgs::Vec3;
using radgs::Vec4;

Mat3
IndexToPhysical(const ImageBase<3>::DirectionType & D, const ImageBase<3>::SpacingType & S)
{
  Mat3 A;
  for (int r = 0; r < 3; ++r)
  {
    for (int c = 0; c < 3; ++c)
    {
      A(r, c) = D[r][c] * S[c];
    }
  }
  return A;
}
} // namespace

RadiativeGaussianSource::RadiativeGaussianSource()
{
  m_Size.Fill(1);
  m_Spacing.Fill(1.0);
  m_Origin.Fill(0.0);
  m_Direction.SetIdentity();
}

void
RadiativeGaussianSource::SetGaussians(const RadiativeGaussianSet & set)
{
  m_Gaussians = set;
  this->Modified();
}

void
RadiativeGaussianSource::SetReferenceImage(const ImageBase<3> * image)
{
  if (!image)
  {
    itkExceptionMacro(<< "SetReferenceImage: null image");
  }
  const auto region = image->GetLargestPossibleRegion();
  m_Size = region.GetSize();
  // Keep the geometry of the region's first voxel even when its index is not 0.
  image->TransformIndexToPhysicalPoint(region.GetIndex(), m_Origin);
  m_Spacing = image->GetSpacing();
  m_Direction = image->GetDirection();
  this->Modified();
}

void
RadiativeGaussianSource::GenerateOutputInformation()
{
  OutputImageType * out = this->GetOutput();
  for (unsigned d = 0; d < 3; ++d)
  {
    if (m_Size[d] == 0)
    {
      itkExceptionMacro(<< "the output grid is empty (size " << m_Size << ")");
    }
    if (!(m_Spacing[d] > 0.0) || !std::isfinite(m_Spacing[d]) || !std::isfinite(m_Origin[d]))
    {
      itkExceptionMacro(<< "the output grid has a non-positive or non-finite spacing or origin");
    }
  }
  const Mat3 A = IndexToPhysical(m_Direction, m_Spacing);
  if (!std::isfinite(A.determinant()) || std::abs(A.determinant()) < 1e-9 * m_Spacing[0] * m_Spacing[1] * m_Spacing[2])
  {
    itkExceptionMacro(<< "the output direction matrix is singular");
  }
  RegionType region;
  region.SetSize(m_Size);
  out->SetLargestPossibleRegion(region);
  out->SetSpacing(m_Spacing);
  out->SetOrigin(m_Origin);
  out->SetDirection(m_Direction);
}

void
RadiativeGaussianSource::EnlargeOutputRequestedRegion(DataObject * output)
{
  // Each Gaussian writes into a box of the whole grid: generate all of it.
  output->SetRequestedRegionToLargestPossibleRegion();
}

void
RadiativeGaussianSource::Prepare()
{
  m_Gaussians.Validate();
  const Mat3         A = IndexToPhysical(m_Direction, m_Spacing);
  const Mat3         Ainv = A.inverse();
  const Vec3         O(m_Origin[0], m_Origin[1], m_Origin[2]);
  const double       k = m_CutoffSigma;
  const unsigned int n = m_Gaussians.GetNumberOfGaussians();
  m_Prepared.resize(n);
  for (unsigned int i = 0; i < n; ++i)
  {
    const double * q = m_Gaussians.GetGaussianParameters(i);
    const Mat3     R = radgs::QuaternionToRotation(Vec4(q[4], q[5], q[6], q[7]));
    const Vec3     s(q[8], q[9], q[10]);
    const Mat3     M = radgs::InverseCovariance(R, s);
    // Tight index-space box of the k-sigma ellipsoid: half extent along index
    // axis j is k sqrt((A^-1 Sigma A^-T)_jj).
    const Mat3 SigmaIdx = Ainv * radgs::Covariance(R, s) * Ainv.transpose();
    const Vec3 c = Ainv * (Vec3(q[1], q[2], q[3]) - O);
    Prepared & p = m_Prepared[i];
    p.Rho = q[0];
    for (int d = 0; d < 3; ++d)
    {
      p.P[d] = q[1 + d];
      const double h = k * std::sqrt(SigmaIdx(d, d));
      const double lo = std::ceil(c[d] - h);
      const double hi = std::floor(c[d] + h);
      p.Lower[d] = static_cast<IndexValueType>(std::max(lo, 0.0));
      p.Upper[d] = static_cast<IndexValueType>(std::min(hi, static_cast<double>(m_Size[d]) - 1.0));
      if (hi < 0.0 || lo > static_cast<double>(m_Size[d]) - 1.0)
      {
        p.Lower[d] = 1;
        p.Upper[d] = 0;
      }
    }
    for (int r = 0; r < 3; ++r)
    {
      for (int cc = 0; cc < 3; ++cc)
      {
        p.M[3 * r + cc] = M(r, cc);
      }
    }
  }
}

void
RadiativeGaussianSource::BeforeThreadedGenerateData()
{
  this->Prepare();
  m_EvaluationCounter = 0;
  OutputImageType * out = this->GetOutput();
  out->FillBuffer(0.0f);
}

void
RadiativeGaussianSource::DynamicThreadedGenerateData(const RegionType & region)
{
  OutputImageType *   out = this->GetOutput();
  float *             buffer = out->GetBufferPointer();
  const auto          bufRegion = out->GetBufferedRegion();
  const SizeValueType nx = bufRegion.GetSize()[0];
  const SizeValueType nxy = nx * bufRegion.GetSize()[1];
  const Mat3          A = IndexToPhysical(m_Direction, m_Spacing);
  const Vec3          O(m_Origin[0], m_Origin[1], m_Origin[2]);
  const double        maxQ = m_CutoffSigma * m_CutoffSigma;
  const Index<3>      rLo = region.GetIndex();
  Index<3>            rHi;
  for (int d = 0; d < 3; ++d)
  {
    rHi[d] = rLo[d] + static_cast<IndexValueType>(region.GetSize()[d]) - 1;
  }
  SizeValueType evaluations = 0;
  for (const Prepared & g : m_Prepared)
  {
    Index<3> lo, hi;
    bool     empty = false;
    for (int d = 0; d < 3; ++d)
    {
      lo[d] = std::max(g.Lower[d], rLo[d]);
      hi[d] = std::min(g.Upper[d], rHi[d]);
      empty = empty || lo[d] > hi[d];
    }
    if (empty)
    {
      continue;
    }
    Mat3 M;
    M << g.M[0], g.M[1], g.M[2], g.M[3], g.M[4], g.M[5], g.M[6], g.M[7], g.M[8];
    const Vec3   P(g.P[0], g.P[1], g.P[2]);
    const Vec3   step = A.col(0);
    const Vec3   Mstep = M * step;
    const double stepQ = step.dot(Mstep);
    for (IndexValueType z = lo[2]; z <= hi[2]; ++z)
    {
      for (IndexValueType y = lo[1]; y <= hi[1]; ++y)
      {
        // Q(x) along the row is a quadratic in x: Q0 + 2 x b + x^2 stepQ.
        const Vec3   d0 = O + A * Vec3(static_cast<double>(lo[0]), static_cast<double>(y), static_cast<double>(z)) - P;
        const double Q0 = d0.dot(M * d0);
        const double b = d0.dot(Mstep);
        float *      row = buffer + static_cast<SizeValueType>(z) * nxy + static_cast<SizeValueType>(y) * nx;
        for (IndexValueType x = lo[0]; x <= hi[0]; ++x)
        {
          const double t = static_cast<double>(x - lo[0]);
          const double Q = Q0 + t * (2.0 * b + t * stepQ);
          if (Q <= maxQ)
          {
            row[x] += static_cast<float>(g.Rho * std::exp(-0.5 * Q));
          }
        }
        evaluations += static_cast<SizeValueType>(hi[0] - lo[0] + 1);
      }
    }
  }
  m_EvaluationCounter += evaluations;
}

void
RadiativeGaussianSource::AfterThreadedGenerateData()
{
  m_NumberOfEvaluations = m_EvaluationCounter;
}

void
RadiativeGaussianSource::ComputeGradient(const OutputImageType * upstream, std::vector<double> & gradient)
{
  if (!upstream)
  {
    itkExceptionMacro(<< "ComputeGradient: null upstream image");
  }
  const auto region = upstream->GetBufferedRegion();
  for (unsigned d = 0; d < 3; ++d)
  {
    if (region.GetSize()[d] != m_Size[d] || region.GetIndex()[d] != 0 ||
        std::abs(upstream->GetSpacing()[d] - m_Spacing[d]) > 1e-6 * m_Spacing[d] ||
        std::abs(upstream->GetOrigin()[d] - m_Origin[d]) > 1e-6 * m_Spacing[d])
    {
      itkExceptionMacro(<< "ComputeGradient: the upstream image is not on the output grid");
    }
  }
  this->Prepare();
  const unsigned int n = m_Gaussians.GetNumberOfGaussians();
  gradient.assign(static_cast<size_t>(n) * RadiativeGaussianSet::ParametersPerGaussian, 0.0);
  const float *       buffer = upstream->GetBufferPointer();
  const SizeValueType nx = m_Size[0];
  const SizeValueType nxy = nx * m_Size[1];
  const Mat3          A = IndexToPhysical(m_Direction, m_Spacing);
  const Vec3          O(m_Origin[0], m_Origin[1], m_Origin[2]);
  const double        maxQ = m_CutoffSigma * m_CutoffSigma;
  MultiThreaderBase * mt = this->GetMultiThreader();
  mt->SetNumberOfWorkUnits(this->GetNumberOfWorkUnits());
  mt->ParallelizeArray(
    0,
    n,
    [&](SizeValueType i) {
      const Prepared & g = m_Prepared[i];
      if (g.Lower[0] > g.Upper[0] || g.Lower[1] > g.Upper[1] || g.Lower[2] > g.Upper[2])
      {
        return;
      }
      Mat3 M;
      M << g.M[0], g.M[1], g.M[2], g.M[3], g.M[4], g.M[5], g.M[6], g.M[7], g.M[8];
      const Vec3 P(g.P[0], g.P[1], g.P[2]);
      double     gRho = 0.0;
      Vec3       gP = Vec3::Zero();
      Mat3       gM = Mat3::Zero();
      for (IndexValueType z = g.Lower[2]; z <= g.Upper[2]; ++z)
      {
        for (IndexValueType y = g.Lower[1]; y <= g.Upper[1]; ++y)
        {
          const float * row = buffer + static_cast<SizeValueType>(z) * nxy + static_cast<SizeValueType>(y) * nx;
          for (IndexValueType x = g.Lower[0]; x <= g.Upper[0]; ++x)
          {
            const double w = row[x];
            if (w == 0.0)
            {
              continue;
            }
            const Vec3 d = O + A * Vec3(static_cast<double>(x), static_cast<double>(y), static_cast<double>(z)) - P;
            radgs::AccumulateDensityGradient(g.Rho, M, d, maxQ, w, gRho, gP, gM);
          }
        }
      }
      const double * q = m_Gaussians.GetGaussianParameters(static_cast<unsigned int>(i));
      double *       out = gradient.data() + i * RadiativeGaussianSet::ParametersPerGaussian;
      out[0] = gRho;
      for (int d = 0; d < 3; ++d)
      {
        out[1 + d] = gP[d];
      }
      Vec4 gq = Vec4::Zero();
      Vec3 gs = Vec3::Zero();
      radgs::ChainInverseCovarianceGradient(Vec4(q[4], q[5], q[6], q[7]), Vec3(q[8], q[9], q[10]), gM, gq, gs);
      for (int d = 0; d < 4; ++d)
      {
        out[4 + d] = gq[d];
      }
      for (int d = 0; d < 3; ++d)
      {
        out[8 + d] = gs[d];
      }
    },
    nullptr);
}

void
RadiativeGaussianSource::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Gaussians: " << m_Gaussians.GetNumberOfGaussians() << std::endl;
  os << indent << "Size: " << m_Size << std::endl;
  os << indent << "Spacing: " << m_Spacing << std::endl;
  os << indent << "Origin: " << m_Origin << std::endl;
  os << indent << "Direction: " << m_Direction << std::endl;
  os << indent << "CutoffSigma: " << m_CutoffSigma << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
}
} // namespace itk
