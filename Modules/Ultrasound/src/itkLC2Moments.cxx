/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkLC2Moments.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

namespace itk
{
namespace spinereg
{
LC2Moments &
LC2Moments::operator+=(const LC2Moments & o)
{
  N += o.N;
  Sp += o.Sp;
  SR += o.SR;
  Spp += o.Spp;
  SpR += o.SpR;
  SRR += o.SRR;
  SU += o.SU;
  SUp += o.SUp;
  SUR += o.SUR;
  SUU += o.SUU;
  OccN += o.OccN;
  OccSU += o.OccSU;
  OccSUU += o.OccSUU;
  BoneN += o.BoneN;
  BoneSU += o.BoneSU;
  BoneSUU += o.BoneSUU;
  OutsideN += o.OutsideN;
  OutsideSU += o.OutsideSU;
  OutsideSUU += o.OutsideSUU;
  return *this;
}

LC2Result
ComputeLC2FromMoments(const LC2Moments & m, double uMax, double minimumVariance)
{
  LC2Result    res;
  const double total = m.GetTotalCount() + m.OutsideN;
  res.NumberOfVoxels = total;
  if (!(m.GetTotalCount() > 0.0))
  {
    return res;
  }
  const double sumU = m.SU + m.OccSU + m.BoneSU + m.OutsideSU;
  const double sumUU = m.SUU + m.OccSUU + m.BoneSUU + m.OutsideSUU;
  const double meanU = sumU / total;
  const double varU = std::max(0.0, sumUU / total - meanU * meanU);
  res.VarianceU = varU;
  if (!(varU > minimumVariance))
  {
    return res;
  }

  double sse = 0.0;
  // Fit set: minimise sum (U - a p - b R - g)^2 through the normal equations.
  if (m.N > 0.0)
  {
    // Centre p and R first (better conditioned than raw sums of p ~ -1400).
    const double mp = m.Sp / m.N;
    const double mR = m.SR / m.N;
    const double mU = m.SU / m.N;
    // Equivalent centred system: columns (p - mp), (R - mR), 1.
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    C(0, 0) = std::max(0.0, m.Spp - m.N * mp * mp);
    C(0, 1) = C(1, 0) = m.SpR - m.N * mp * mR;
    C(1, 1) = std::max(0.0, m.SRR - m.N * mR * mR);
    C(2, 2) = m.N;
    Eigen::Vector3d c(m.SUp - m.N * mp * mU, m.SUR - m.N * mR * mU, m.SU);
    // Jacobi scaling, then a pseudo-inverse through the symmetric eigen-decomposition.
    Eigen::Vector3d s;
    for (int i = 0; i < 3; ++i)
    {
      s[i] = C(i, i) > 0.0 ? 1.0 / std::sqrt(C(i, i)) : 0.0;
    }
    const Eigen::Matrix3d                                Cs = s.asDiagonal() * C * s.asDiagonal();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(Cs);
    const Eigen::Vector3d                                ev = es.eigenvalues();
    const double                                         emax = std::max(ev.cwiseAbs().maxCoeff(), 1e-300);
    Eigen::Vector3d                                      inv = Eigen::Vector3d::Zero();
    int                                                  rank = 0;
    for (int i = 0; i < 3; ++i)
    {
      if (ev[i] > 1e-10 * emax)
      {
        inv[i] = 1.0 / ev[i];
        ++rank;
      }
    }
    const Eigen::Matrix3d Pinv = es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
    const Eigen::Vector3d ys = Pinv * (s.asDiagonal() * c);
    const Eigen::Vector3d y = s.asDiagonal() * ys; // coefficients of (p - mp), (R - mR), 1
    res.Alpha = y[0];
    res.Beta = y[1];
    res.Gamma = y[2] - y[0] * mp - y[1] * mR;
    res.Rank = rank;
    // sum (U - x.q)^2 in the centred form: [SUU - N mU^2] - 2 y.c + y^T C y over
    // the two centred columns (the constant column fits the mean exactly).
    const double ssU = std::max(0.0, m.SUU - m.N * mU * mU);
    const double yc0 = y[0] * c[0] + y[1] * c[1];
    const double yCy = y[0] * (C(0, 0) * y[0] + C(0, 1) * y[1]) + y[1] * (C(1, 0) * y[0] + C(1, 1) * y[1]);
    sse += std::max(0.0, ssU - 2.0 * yc0 + yCy);
  }
  if (m.OccN > 0.0)
  {
    res.Psi = m.OccSU / m.OccN;
    sse += std::max(0.0, m.OccSUU - m.OccN * res.Psi * res.Psi);
  }
  if (m.BoneN > 0.0)
  {
    sse += std::max(0.0, m.BoneSUU - 2.0 * uMax * m.BoneSU + m.BoneN * uMax * uMax);
  }
  if (m.OutsideN > 0.0)
  {
    sse += std::max(0.0, m.OutsideSUU - m.OutsideSU * m.OutsideSU / m.OutsideN);
  }
  res.SumSquaredResiduals = sse;
  res.LC2 = 1.0 - sse / (total * varU);
  res.Valid = true;
  return res;
}

} // namespace spinereg
} // namespace itk
