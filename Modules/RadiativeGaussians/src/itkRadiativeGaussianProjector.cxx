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
  m_Rays.clear();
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
  if (!m_Prepared.empty() && !m_Rays.empty() && m_PreparedTime == this->GetMTime())
  {
    return; // Render() then ComputeGradient() on the same state prepare once
  }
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
  // Detector homogeneous coordinates: x - source = B (i, j, 1) lambda, B = [su u, sv v, origin - source].
  const Vec3 S = ToVec(m_View.GetSource());
  Mat3       B;
  B.col(0) = ToVec(m_View.GetDetectorU()) * m_View.GetSpacing()[0];
  B.col(1) = ToVec(m_View.GetDetectorV()) * m_View.GetSpacing()[1];
  B.col(2) = ToVec(m_View.GetDetectorOrigin()) - S;
  const Mat3 Binv = B.inverse();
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
    // Exact detector bounding box of the k-sigma ellipsoid {x : (x-P)^T M (x-P) <= k^2},
    // which is the set of rays with E <= k^2: the ellipsoid's outline on the
    // detector is the conic C* = Binv (k^2 Sigma - D D^T) Binv^T (dual conic,
    // D = P - source), and its vertical / horizontal tangents i, j solve
    // C00 - 2 i C02 + i^2 C22 = 0 (and the same with C11, C12).
    const Vec3   h = Binv * (P - S);
    const Mat3   G = Binv * (k * k * Sigma) * Binv.transpose();
    const double C22 = G(2, 2) - h[2] * h[2];
    const double C00 = G(0, 0) - h[0] * h[0], C02 = G(0, 2) - h[0] * h[2];
    const double C11 = G(1, 1) - h[1] * h[1], C12 = G(1, 2) - h[1] * h[2];
    const double discI = C02 * C02 - C00 * C22, discJ = C12 * C12 - C11 * C22;
    if (!(h[2] > 0.0) || !(C22 < -1e-12 * G(2, 2)) || !(discI >= 0.0) || !(discJ >= 0.0))
    {
      // The ellipsoid reaches the source plane: test every pixel (the exact integral still applies).
      g.I0 = 0;
      g.I1 = nu - 1;
      g.J0 = 0;
      g.J1 = nv - 1;
    }
    else
    {
      // C22 < 0: the roots (C02 -+ sqrt(disc)) / C22 in increasing order.
      const double iMin = (C02 + std::sqrt(discI)) / C22, iMax = (C02 - std::sqrt(discI)) / C22;
      const double jMin = (C12 + std::sqrt(discJ)) / C22, jMax = (C12 - std::sqrt(discJ)) / C22;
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
  if (m_Rays.empty())
  {
    m_Rays = this->ComputeRayTable();
  }
  m_RayData = this->ComputeGaussianRayData(S);
  m_PreparedTime = this->GetMTime();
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
  const std::vector<double> &          rays = m_Rays;
  const double                         maxE = m_CutoffSigma * m_CutoffSigma;
  const std::vector<GaussianRayData> & data = m_RayData;
  std::atomic<SizeValueType>           pairs{ 0 };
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
      const int tu = static_cast<int>(tile % ntu), tv = static_cast<int>(tile / ntu);
      const int i0 = tu * T, i1 = std::min(nu, i0 + T) - 1;
      const int j0 = tv * T, j1 = std::min(nv, j0 + T) - 1;
      // Gaussian by Gaussian over its box inside the tile, into a tile buffer:
      // each pixel still sums its Gaussians in set order (the list is sorted).
      const int           tw = i1 - i0 + 1;
      std::vector<double> acc(static_cast<size_t>(tw) * (j1 - j0 + 1), 0.0);
      SizeValueType       localPairs = 0;
      for (unsigned int gi : list)
      {
        const Prepared &        g = m_Prepared[gi];
        const GaussianRayData & rd = data[gi];
        const int               gi0 = std::max(i0, g.I0), gi1 = std::min(i1, g.I1);
        const int               gj0 = std::max(j0, g.J0), gj1 = std::min(j1, g.J1);
        const double m0 = rd.M6[0], m1 = rd.M6[1], m2 = rd.M6[2], m3 = rd.M6[3], m4 = rd.M6[4], m5 = rd.M6[5];
        const double d0 = rd.MDelta[0], d1 = rd.MDelta[1], d2 = rd.MDelta[2], C = rd.C, rho = g.Rho;
        for (int j = gj0; j <= gj1; ++j)
        {
          const double * r = rays.data() + RayStride * (static_cast<size_t>(j) * nu + gi0);
          double *       out = acc.data() + static_cast<size_t>(j - j0) * tw + (gi0 - i0);
          for (int i = gi0; i <= gi1; ++i, r += RayStride, ++out)
          {
            const double a = r[3] * m0 + r[4] * m1 + r[5] * m2 + r[6] * m3 + r[7] * m4 + r[8] * m5;
            const double b = r[0] * d0 + r[1] * d1 + r[2] * d2;
            const double E = C - b * b / a;
            if (E <= maxE)
            {
              *out += rho * std::sqrt(TwoPi / a) * std::exp(-0.5 * E);
            }
          }
          localPairs += static_cast<SizeValueType>(std::max(0, gi1 - gi0 + 1));
        }
      }
      for (int j = j0; j <= j1; ++j)
      {
        const double * in = acc.data() + static_cast<size_t>(j - j0) * tw;
        float *        row = buffer + static_cast<size_t>(j) * nu;
        for (int i = i0; i <= i1; ++i)
        {
          row[i] = static_cast<float>(in[i - i0]);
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
  const float *                        up = upstream->GetBufferPointer();
  const int                            nu = static_cast<int>(m_View.GetSize()[0]);
  const double                         maxE = m_CutoffSigma * m_CutoffSigma;
  const std::vector<double> &          rays = m_Rays;
  const std::vector<GaussianRayData> & data = m_RayData;
  std::atomic<SizeValueType>           pairs{ 0 };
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
