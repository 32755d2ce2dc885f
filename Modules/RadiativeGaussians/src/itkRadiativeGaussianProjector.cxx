/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianProjector.h"
#include "itkRadiativeGaussianKernels.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

namespace itk
{
namespace
{
using radgs::Mat3;
using radgs::Vec3;
using radgs::Vec4;
constexpr double TwoPi = 6.283185307179586476925286766559;

Vec3
ToVec(const XRayViewGeometry::PointType & p)
{
  return Vec3(p[0], p[1], p[2]);
}
Vec3
ToVec(const XRayViewGeometry::VectorType & p)
{
  return Vec3(p[0], p[1], p[2]);
}
Mat3
ToMat(const double * m)
{
  Mat3 M;
  M << m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8];
  return M;
}
} // namespace

RadiativeGaussianProjector::RadiativeGaussianProjector()
{
  m_Pose = PoseType::New();
  m_MultiThreader = MultiThreaderBase::New();
  m_NumberOfWorkUnits = m_MultiThreader->GetNumberOfWorkUnits();
}

void
RadiativeGaussianProjector::SetGaussians(const RadiativeGaussianSet & set)
{
  m_Gaussians = set;
  this->Modified();
}

void
RadiativeGaussianProjector::SetView(const XRayViewGeometry & view)
{
  m_View = view;
  this->Modified();
}

void
RadiativeGaussianProjector::SetPose(const PoseType * pose)
{
  m_Pose = PoseType::New();
  if (pose)
  {
    if (pose->GetComputeZYX())
    {
      itkExceptionMacro(<< "SetPose: only the default ZXY Euler order is supported");
    }
    m_Pose->SetFixedParameters(pose->GetFixedParameters());
    m_Pose->SetParameters(pose->GetParameters());
  }
  this->Modified();
}

void
RadiativeGaussianProjector::Prepare()
{
  if (m_Gaussians.Empty())
  {
    itkExceptionMacro(<< "the Gaussian set is empty");
  }
  m_Gaussians.Validate();
  m_View.Validate();
  const Vec3 angles(m_Pose->GetAngleX(), m_Pose->GetAngleY(), m_Pose->GetAngleZ());
  const Mat3 Rp = radgs::EulerZXYRotation(angles);
  Vec3       c, t;
  for (int d = 0; d < 3; ++d)
  {
    c[d] = m_Pose->GetCenter()[d];
    t[d] = m_Pose->GetTranslation()[d];
  }
  const double       k = m_CutoffSigma;
  const int          nu = static_cast<int>(m_View.GetSize()[0]);
  const int          nv = static_cast<int>(m_View.GetSize()[1]);
  const unsigned int n = m_Gaussians.GetNumberOfGaussians();
  m_Prepared.resize(n);
  SizeValueType visible = 0;
  for (unsigned int i = 0; i < n; ++i)
  {
    const double * q = m_Gaussians.GetGaussianParameters(i);
    const Mat3     R = Rp * radgs::QuaternionToRotation(Vec4(q[4], q[5], q[6], q[7]));
    const Vec3     s(q[8], q[9], q[10]);
    const Mat3     M = radgs::InverseCovariance(R, s);
    const Mat3     Sigma = radgs::Covariance(R, s);
    const Vec3     P = Rp * (Vec3(q[1], q[2], q[3]) - c) + c + t;
    Prepared &     g = m_Prepared[i];
    g.Rho = q[0];
    for (int d = 0; d < 3; ++d)
    {
      g.P[d] = P[d];
      for (int e = 0; e < 3; ++e)
      {
        g.M[3 * d + e] = M(d, e);
      }
    }
    // Project the corners of the k-sigma box; the box's projection contains
    // the ellipsoid's when the box is in front of the source.
    double iMin = std::numeric_limits<double>::infinity(), iMax = -iMin, jMin = iMin, jMax = -iMin;
    bool   behind = false;
    for (int corner = 0; corner < 8; ++corner)
    {
      XRayViewGeometry::PointType x;
      for (int d = 0; d < 3; ++d)
      {
        const double h = k * std::sqrt(Sigma(d, d));
        x[d] = P[d] + (((corner >> d) & 1) ? h : -h);
      }
      double pi = 0, pj = 0;
      if (!m_View.Project(x, pi, pj))
      {
        behind = true;
        break;
      }
      iMin = std::min(iMin, pi);
      iMax = std::max(iMax, pi);
      jMin = std::min(jMin, pj);
      jMax = std::max(jMax, pj);
    }
    if (behind)
    {
      // Straddles the source plane: test every pixel (the exact integral still applies).
      g.I0 = 0;
      g.I1 = nu - 1;
      g.J0 = 0;
      g.J1 = nv - 1;
    }
    else
    {
      g.I0 = static_cast<int>(std::max(0.0, std::ceil(iMin)));
      g.I1 = static_cast<int>(std::min(static_cast<double>(nu - 1), std::floor(iMax)));
      g.J0 = static_cast<int>(std::max(0.0, std::ceil(jMin)));
      g.J1 = static_cast<int>(std::min(static_cast<double>(nv - 1), std::floor(jMax)));
      if (iMax < 0.0 || jMax < 0.0 || iMin > nu - 1 || jMin > nv - 1)
      {
        g.I0 = 1;
        g.I1 = 0;
      }
    }
    if (g.I0 <= g.I1 && g.J0 <= g.J1)
    {
      ++visible;
    }
  }
  m_NumberOfVisibleGaussians = visible;
}

std::vector<double>
RadiativeGaussianProjector::ComputeRayTable() const
{
  const int           nu = static_cast<int>(m_View.GetSize()[0]);
  const int           nv = static_cast<int>(m_View.GetSize()[1]);
  const Vec3          S = ToVec(m_View.GetSource());
  const Vec3          O = ToVec(m_View.GetDetectorOrigin());
  const Vec3          du = ToVec(m_View.GetDetectorU()) * m_View.GetSpacing()[0];
  const Vec3          dv = ToVec(m_View.GetDetectorV()) * m_View.GetSpacing()[1];
  std::vector<double> rays(RayStride * static_cast<size_t>(nu) * nv);
  for (int j = 0; j < nv; ++j)
  {
    for (int i = 0; i < nu; ++i)
    {
      const Vec3 w = (O + i * du + j * dv - S).normalized();
      double *   r = rays.data() + RayStride * (static_cast<size_t>(j) * nu + i);
      r[0] = w[0];
      r[1] = w[1];
      r[2] = w[2];
      r[3] = w[0] * w[0];
      r[4] = w[1] * w[1];
      r[5] = w[2] * w[2];
      r[6] = 2 * w[0] * w[1];
      r[7] = 2 * w[0] * w[2];
      r[8] = 2 * w[1] * w[2];
    }
  }
  return rays;
}

std::vector<RadiativeGaussianProjector::GaussianRayData>
RadiativeGaussianProjector::ComputeGaussianRayData(const Eigen::Vector3d & source) const
{
  std::vector<GaussianRayData> data(m_Prepared.size());
  for (size_t i = 0; i < m_Prepared.size(); ++i)
  {
    const Prepared &  g = m_Prepared[i];
    const Mat3        M = ToMat(g.M);
    const Vec3        Delta = source - Vec3(g.P[0], g.P[1], g.P[2]);
    const Vec3        MD = M * Delta;
    GaussianRayData & d = data[i];
    d.M6[0] = M(0, 0);
    d.M6[1] = M(1, 1);
    d.M6[2] = M(2, 2);
    d.M6[3] = M(0, 1);
    d.M6[4] = M(0, 2);
    d.M6[5] = M(1, 2);
    for (int k = 0; k < 3; ++k)
    {
      d.MDelta[k] = MD[k];
      d.Delta[k] = Delta[k];
    }
    d.C = Delta.dot(MD);
  }
  return data;
}

RadiativeGaussianProjector::ImageType::Pointer
RadiativeGaussianProjector::Render()
{
  this->Prepare();
  if (m_NumberOfVisibleGaussians == 0)
  {
    itkExceptionMacro(<< "the view misses the Gaussians: none of the " << m_Gaussians.GetNumberOfGaussians()
                      << " Gaussians projects onto the detector");
  }
  ImageType::Pointer                     image = m_View.AllocateImage();
  float *                                buffer = image->GetBufferPointer();
  const int                              nu = static_cast<int>(m_View.GetSize()[0]);
  const int                              nv = static_cast<int>(m_View.GetSize()[1]);
  const int                              T = static_cast<int>(m_TileSize);
  const int                              ntu = (nu + T - 1) / T;
  const int                              ntv = (nv + T - 1) / T;
  std::vector<std::vector<unsigned int>> tiles(static_cast<size_t>(ntu) * ntv);
  for (unsigned int i = 0; i < m_Prepared.size(); ++i)
  {
    const Prepared & g = m_Prepared[i];
    if (g.I0 > g.I1 || g.J0 > g.J1)
    {
      continue;
    }
    for (int tv = g.J0 / T; tv <= g.J1 / T; ++tv)
    {
      for (int tu = g.I0 / T; tu <= g.I1 / T; ++tu)
      {
        tiles[static_cast<size_t>(tv) * ntu + tu].push_back(i);
      }
    }
  }
  const std::vector<double>          rays = this->ComputeRayTable();
  const Vec3                         S = ToVec(m_View.GetSource());
  const double                       maxE = m_CutoffSigma * m_CutoffSigma;
  const std::vector<GaussianRayData> data = this->ComputeGaussianRayData(S);
  std::atomic<SizeValueType>         pairs{ 0 };
  m_MultiThreader->SetNumberOfWorkUnits(m_NumberOfWorkUnits);
  m_MultiThreader->ParallelizeArray(
    0,
    tiles.size(),
    [&](SizeValueType tile) {
      const auto & list = tiles[tile];
      if (list.empty())
      {
        return;
      }
      const int     tu = static_cast<int>(tile % ntu), tv = static_cast<int>(tile / ntu);
      const int     i0 = tu * T, i1 = std::min(nu, i0 + T) - 1;
      const int     j0 = tv * T, j1 = std::min(nv, j0 + T) - 1;
      SizeValueType localPairs = 0;
      for (int j = j0; j <= j1; ++j)
      {
        for (int i = i0; i <= i1; ++i)
        {
          const double * r = rays.data() + RayStride * (static_cast<size_t>(j) * nu + i);
          double         sum = 0.0;
          for (unsigned int gi : list)
          {
            const Prepared & g = m_Prepared[gi];
            if (i < g.I0 || i > g.I1 || j < g.J0 || j > g.J1)
            {
              continue;
            }
            ++localPairs;
            const GaussianRayData & rd = data[gi];
            const double            a =
              r[3] * rd.M6[0] + r[4] * rd.M6[1] + r[5] * rd.M6[2] + r[6] * rd.M6[3] + r[7] * rd.M6[4] + r[8] * rd.M6[5];
            const double b = r[0] * rd.MDelta[0] + r[1] * rd.MDelta[1] + r[2] * rd.MDelta[2];
            const double E = rd.C - b * b / a;
            if (E <= maxE)
            {
              sum += g.Rho * std::sqrt(TwoPi / a) * std::exp(-0.5 * E);
            }
          }
          buffer[static_cast<size_t>(j) * nu + i] = static_cast<float>(sum);
        }
      }
      pairs += localPairs;
    },
    nullptr);
  m_NumberOfPairs = pairs;
  return image;
}

void
RadiativeGaussianProjector::ComputeGradient(const ImageType *     upstream,
                                            std::vector<double> & setGradient,
                                            PoseGradientType *    poseGradient)
{
  this->Prepare();
  m_View.CheckImageMatches(upstream, "the upstream gradient image");
  const unsigned int     n = m_Gaussians.GetNumberOfGaussians();
  constexpr unsigned int NP = RadiativeGaussianSet::ParametersPerGaussian;
  setGradient.assign(static_cast<size_t>(n) * NP, 0.0);
  std::vector<double> poseParts(static_cast<size_t>(n) * 6, 0.0);

  const Vec3 angles(m_Pose->GetAngleX(), m_Pose->GetAngleY(), m_Pose->GetAngleZ());
  Mat3       dRp[3];
  const Mat3 Rp = radgs::EulerZXYRotation(angles, dRp);
  Vec3       c;
  for (int d = 0; d < 3; ++d)
  {
    c[d] = m_Pose->GetCenter()[d];
  }
  const float *                      up = upstream->GetBufferPointer();
  const int                          nu = static_cast<int>(m_View.GetSize()[0]);
  const Vec3                         S = ToVec(m_View.GetSource());
  const double                       maxE = m_CutoffSigma * m_CutoffSigma;
  const std::vector<double>          rays = this->ComputeRayTable();
  const std::vector<GaussianRayData> data = this->ComputeGaussianRayData(S);
  std::atomic<SizeValueType>         pairs{ 0 };
  m_MultiThreader->SetNumberOfWorkUnits(m_NumberOfWorkUnits);
  m_MultiThreader->ParallelizeArray(
    0,
    n,
    [&](SizeValueType gi) {
      const Prepared & g = m_Prepared[gi];
      if (g.I0 > g.I1 || g.J0 > g.J1)
      {
        return;
      }
      const Mat3              M = ToMat(g.M);
      const GaussianRayData & rd = data[gi];
      // Sufficient statistics over the rays (Delta = s - p is shared by all of them), t = b / a:
      //   gP = M (Delta sum(wv) - u),  u = sum(wv t omega),
      //   gM = -1/2 [sum(wv) Delta Delta^T - Delta u^T - u Delta^T + sum(wv (1/a + t^2) omega omega^T)].
      double        gRho = 0.0, sw = 0.0;
      double        swt[3] = { 0, 0, 0 };
      double        s2[6] = { 0, 0, 0, 0, 0, 0 };
      SizeValueType localPairs = 0;
      for (int j = g.J0; j <= g.J1; ++j)
      {
        for (int i = g.I0; i <= g.I1; ++i)
        {
          const double w = up[static_cast<size_t>(j) * nu + i];
          if (w == 0.0)
          {
            continue;
          }
          ++localPairs;
          const double * r = rays.data() + RayStride * (static_cast<size_t>(j) * nu + i);
          const double   a =
            r[3] * rd.M6[0] + r[4] * rd.M6[1] + r[5] * rd.M6[2] + r[6] * rd.M6[3] + r[7] * rd.M6[4] + r[8] * rd.M6[5];
          const double b = r[0] * rd.MDelta[0] + r[1] * rd.MDelta[1] + r[2] * rd.MDelta[2];
          const double E = rd.C - b * b / a;
          if (!(E <= maxE))
          {
            continue;
          }
          const double unit = std::sqrt(TwoPi / a) * std::exp(-0.5 * E);
          gRho += w * unit;
          const double wv = w * g.Rho * unit;
          const double t = b / a;
          sw += wv;
          const double wt = wv * t;
          swt[0] += wt * r[0];
          swt[1] += wt * r[1];
          swt[2] += wt * r[2];
          const double c2 = wv * (1.0 / a + t * t);
          // r[3..8] = wx^2, wy^2, wz^2, 2 wx wy, 2 wx wz, 2 wy wz
          s2[0] += c2 * r[3];
          s2[1] += c2 * r[4];
          s2[2] += c2 * r[5];
          s2[3] += c2 * r[6];
          s2[4] += c2 * r[7];
          s2[5] += c2 * r[8];
        }
      }
      const Vec3 Delta(rd.Delta[0], rd.Delta[1], rd.Delta[2]);
      const Vec3 u(swt[0], swt[1], swt[2]);
      const Vec3 gP = M * (Delta * sw - u);
      Mat3       S2;
      S2 << s2[0], 0.5 * s2[3], 0.5 * s2[4], 0.5 * s2[3], s2[1], 0.5 * s2[5], 0.5 * s2[4], 0.5 * s2[5], s2[2];
      const Mat3 gM = -0.5 * (sw * Delta * Delta.transpose() - Delta * u.transpose() - u * Delta.transpose() + S2);
      pairs += localPairs;
      // World -> set coordinates: P' = Rp (p - c) + c + t, M' = Rp M Rp^T.
      const double * q = m_Gaussians.GetGaussianParameters(static_cast<unsigned int>(gi));
      double *       out = setGradient.data() + gi * NP;
      out[0] = gRho;
      const Vec3 gPs = Rp.transpose() * gP;
      for (int d = 0; d < 3; ++d)
      {
        out[1 + d] = gPs[d];
      }
      const Mat3 gMs = Rp.transpose() * gM * Rp;
      Vec4       gq = Vec4::Zero();
      Vec3       gs = Vec3::Zero();
      radgs::ChainInverseCovarianceGradient(Vec4(q[4], q[5], q[6], q[7]), Vec3(q[8], q[9], q[10]), gMs, gq, gs);
      for (int d = 0; d < 4; ++d)
      {
        out[4 + d] = gq[d];
      }
      for (int d = 0; d < 3; ++d)
      {
        out[8 + d] = gs[d];
      }
      // Pose: dP'/dangle_k = dRp_k (p - c); <gM', dRp_k M Rp^T + Rp M dRp_k^T> = 2 <gM' M' Rp, dRp_k>.
      double *   pp = poseParts.data() + gi * 6;
      const Vec3 pc = Vec3(q[1], q[2], q[3]) - c;
      const Mat3 GMR = 2.0 * (0.5 * (gM + gM.transpose())) * M * Rp;
      for (int k = 0; k < 3; ++k)
      {
        pp[k] = gP.dot(dRp[k] * pc) + (GMR.array() * dRp[k].array()).sum();
        pp[3 + k] = gP[k];
      }
    },
    nullptr);
  m_NumberOfPairs = pairs;
  if (poseGradient)
  {
    poseGradient->fill(0.0);
    for (unsigned int i = 0; i < n; ++i)
    {
      for (int k = 0; k < 6; ++k)
      {
        (*poseGradient)[k] += poseParts[static_cast<size_t>(i) * 6 + k];
      }
    }
  }
}

void
RadiativeGaussianProjector::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Gaussians: " << m_Gaussians.GetNumberOfGaussians() << std::endl;
  os << indent << "View: " << m_View << std::endl;
  os << indent << "Pose parameters: " << m_Pose->GetParameters() << std::endl;
  os << indent << "CutoffSigma: " << m_CutoffSigma << std::endl;
  os << indent << "TileSize: " << m_TileSize << std::endl;
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
  os << indent << "NumberOfPairs: " << m_NumberOfPairs << std::endl;
  os << indent << "NumberOfVisibleGaussians: " << m_NumberOfVisibleGaussians << std::endl;
}
} // namespace itk
