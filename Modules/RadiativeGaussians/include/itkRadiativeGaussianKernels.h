/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianKernels_h
#define itkRadiativeGaussianKernels_h

// Pure numerics of radiative Gaussians: Eigen only, no ITK dependence, so that
// they can be tested (and reused) on their own. Everything is inline because
// these functions sit in the inner loops of the voxelizer and the rasterizer.
//
// One Gaussian has a central density rho, a centre p, a rotation given by a
// quaternion q = (w, x, y, z) (normalised on use) and three log-scales s, so
// that its covariance is Sigma = R diag(exp(2 s)) R^T and its density is
//   rho(x) = rho exp(-1/2 (x - p)^T M (x - p)),  M = Sigma^-1 = R diag(exp(-2 s)) R^T.

#include <Eigen/Core>
#include <Eigen/Dense>

#include <cmath>

namespace itk
{
namespace radgs
{
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat3 = Eigen::Matrix3d;

/** Rotation matrix of the quaternion q = (w, x, y, z) after normalisation.
 * Written in the homogeneous form A(q) / |q|^2 so that its derivative with
 * respect to the unnormalised q is simple (QuaternionRotationDerivatives).
 * \param q quaternion (w, x, y, z), any non-zero length. */
inline Mat3
QuaternionToRotation(const Vec4 & q)
{
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double n2 = q.squaredNorm();
  Mat3         A;
  A << w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y), 2 * (x * y + w * z),
    w * w - x * x + y * y - z * z, 2 * (y * z - w * x), 2 * (x * z - w * y), 2 * (y * z + w * x),
    w * w - x * x - y * y + z * z;
  return A / n2;
}

/** Derivatives dR/dq_j (j = 0..3 for w, x, y, z) of QuaternionToRotation()
 * with respect to the unnormalised quaternion (the normalisation included).
 * \param q quaternion (w, x, y, z), non-zero.
 * \param dR receives the four 3x3 derivative matrices. */
inline void
QuaternionRotationDerivatives(const Vec4 & q, Mat3 dR[4])
{
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double n2 = q.squaredNorm();
  const Mat3   R = QuaternionToRotation(q); // A / n2
  Mat3         dA[4];
  dA[0] << w, -z, y, z, w, -x, -y, x, w;
  dA[1] << x, y, z, y, -x, -w, z, w, -x;
  dA[2] << -y, x, w, x, y, z, -w, z, -y;
  dA[3] << -z, -w, x, w, -z, y, x, y, z;
  for (int j = 0; j < 4; ++j)
  {
    // d(A / n2) = dA / n2 - A * 2 q_j / n2^2 = (dA - 2 q_j R) / n2
    dR[j] = (2.0 * dA[j] - 2.0 * q[j] * R) / n2;
  }
}

/** Inverse covariance M = R diag(exp(-2 s)) R^T.
 * \param R rotation matrix of the Gaussian.
 * \param logScale the three log standard deviations (natural log of mm). */
inline Mat3
InverseCovariance(const Mat3 & R, const Vec3 & logScale)
{
  const Vec3 d(std::exp(-2.0 * logScale[0]), std::exp(-2.0 * logScale[1]), std::exp(-2.0 * logScale[2]));
  return R * d.asDiagonal() * R.transpose();
}

/** Covariance Sigma = R diag(exp(2 s)) R^T (arguments as InverseCovariance()). */
inline Mat3
Covariance(const Mat3 & R, const Vec3 & logScale)
{
  const Vec3 d(std::exp(2.0 * logScale[0]), std::exp(2.0 * logScale[1]), std::exp(2.0 * logScale[2]));
  return R * d.asDiagonal() * R.transpose();
}

/** Chain rule from the gradient G = dL/dM (symmetric, 3x3) of a loss with
 * respect to the inverse covariance M = R(q) diag(exp(-2 s)) R(q)^T to its
 * gradients with respect to the quaternion and the log-scales.
 * \param q the Gaussian's quaternion (w, x, y, z), unnormalised.
 * \param logScale its log-scales.
 * \param G dL/dM (only its symmetric part matters).
 * \param gq receives dL/dq (added to).
 * \param gs receives dL/ds (added to). */
inline void
ChainInverseCovarianceGradient(const Vec4 & q, const Vec3 & logScale, const Mat3 & G, Vec4 & gq, Vec3 & gs)
{
  const Mat3 Gs = 0.5 * (G + G.transpose());
  const Mat3 R = QuaternionToRotation(q);
  const Vec3 d(std::exp(-2.0 * logScale[0]), std::exp(-2.0 * logScale[1]), std::exp(-2.0 * logScale[2]));
  for (int k = 0; k < 3; ++k)
  {
    // dM/ds_k = -2 exp(-2 s_k) r_k r_k^T
    gs[k] += -2.0 * d[k] * R.col(k).dot(Gs * R.col(k));
  }
  // <G, dM> with dM = dR D R^T + R D dR^T  ->  dL/dR = 2 G R D
  const Mat3 gR = 2.0 * Gs * R * d.asDiagonal();
  Mat3       dR[4];
  QuaternionRotationDerivatives(q, dR);
  for (int j = 0; j < 4; ++j)
  {
    gq[j] += (gR.array() * dR[j].array()).sum();
  }
}

/** The pieces of one Gaussian's line integral along a ray, kept for gradients. */
struct LineIntegralTerms
{
  /** Value of the integral (rho times the unit-density integral). */
  double Value{ 0.0 };
  /** The integral with rho = 1 (dValue/drho). */
  double UnitValue{ 0.0 };
  /** a = omega^T M omega. */
  double A{ 0.0 };
  /** Delta* = s + l* omega - p: offset of the ray's Mahalanobis-closest point from the centre. */
  Vec3 ClosestOffset{ Vec3::Zero() };
};

/** Exact integral of rho exp(-1/2 (x-p)^T M (x-p)) along the whole line
 * x(l) = s + l omega (l in mm, omega a unit vector):
 *   integral = rho sqrt(2 pi / a) exp(-E / 2),  a = omega^T M omega,
 *   b = omega^T M (s - p),  E = (s-p)^T M (s-p) - b^2 / a.
 * E is the squared Mahalanobis distance from the centre to the ray. The whole
 * line is used: for a Gaussian further than the cut-off from the source and the
 * detector the truncation to the segment changes the result by less than
 * erfc(k / sqrt 2) / 2.
 * \param rho central density.
 * \param p centre.
 * \param M inverse covariance.
 * \param s a point on the ray (the X-ray source).
 * \param omega unit direction of the ray.
 * \param maxE rays with E > maxE (beyond the cut-off) give 0 and return false.
 * \param terms receives the value and the pieces needed for gradients. */
inline bool
GaussianLineIntegral(double              rho,
                     const Vec3 &        p,
                     const Mat3 &        M,
                     const Vec3 &        s,
                     const Vec3 &        omega,
                     double              maxE,
                     LineIntegralTerms & terms)
{
  const Vec3   delta = s - p;
  const Vec3   Mo = M * omega;
  const double a = omega.dot(Mo);
  const double b = delta.dot(Mo);
  const Vec3   closest = delta - (b / a) * omega;
  const double E = closest.dot(M * closest);
  if (!(E <= maxE))
  {
    terms.Value = 0.0;
    terms.UnitValue = 0.0;
    return false;
  }
  constexpr double twoPi = 6.283185307179586476925286766559;
  terms.A = a;
  terms.ClosestOffset = closest;
  terms.UnitValue = std::sqrt(twoPi / a) * std::exp(-0.5 * E);
  terms.Value = rho * terms.UnitValue;
  return true;
}

/** Adds w times the gradient of one line integral (as computed by
 * GaussianLineIntegral()) with respect to rho, p and M:
 *   d/drho = unit value,  d/dp = value M Delta*,  d/dM = -value/2 (omega omega^T / a + Delta* Delta*^T).
 * \param terms the integral's pieces.
 * \param M inverse covariance.
 * \param omega unit ray direction.
 * \param w upstream weight dLoss/dIntegral.
 * \param gRho, gP, gM accumulators (added to). */
inline void
AccumulateLineIntegralGradient(const LineIntegralTerms & terms,
                               const Mat3 &              M,
                               const Vec3 &              omega,
                               double                    w,
                               double &                  gRho,
                               Vec3 &                    gP,
                               Mat3 &                    gM)
{
  gRho += w * terms.UnitValue;
  const double wv = w * terms.Value;
  gP.noalias() += wv * (M * terms.ClosestOffset);
  gM.noalias() +=
    (-0.5 * wv) * (omega * omega.transpose() / terms.A + terms.ClosestOffset * terms.ClosestOffset.transpose());
}

/** Density of one Gaussian at offset d = x - p; 0 beyond squared Mahalanobis distance maxQ. */
inline double
GaussianDensity(double rho, const Mat3 & M, const Vec3 & d, double maxQ)
{
  const double Q = d.dot(M * d);
  return Q <= maxQ ? rho * std::exp(-0.5 * Q) : 0.0;
}

/** Adds w times the gradient of the density at offset d = x - p with respect
 * to rho, p and M: d/drho = e, d/dp = rho e M d, d/dM = -rho e / 2 d d^T, with
 * e = exp(-Q/2). Nothing is added beyond maxQ (as GaussianDensity()). */
inline void
AccumulateDensityGradient(double       rho,
                          const Mat3 & M,
                          const Vec3 & d,
                          double       maxQ,
                          double       w,
                          double &     gRho,
                          Vec3 &       gP,
                          Mat3 &       gM)
{
  const Vec3   Md = M * d;
  const double Q = d.dot(Md);
  if (!(Q <= maxQ))
  {
    return;
  }
  const double e = std::exp(-0.5 * Q);
  gRho += w * e;
  const double wv = w * rho * e;
  gP.noalias() += wv * Md;
  gM.noalias() += (-0.5 * wv) * (d * d.transpose());
}

/** Rotation of ITK's Euler3DTransform (default ZXY order): R = Rz(az) Rx(ax) Ry(ay).
 * \param angles (ax, ay, az) in radians.
 * \param dR if not null, receives dR/dax, dR/day, dR/daz. */
inline Mat3
EulerZXYRotation(const Vec3 & angles, Mat3 * dR = nullptr)
{
  const double cx = std::cos(angles[0]), sx = std::sin(angles[0]);
  const double cy = std::cos(angles[1]), sy = std::sin(angles[1]);
  const double cz = std::cos(angles[2]), sz = std::sin(angles[2]);
  Mat3         Rx, Ry, Rz, dRx, dRy, dRz;
  Rx << 1, 0, 0, 0, cx, -sx, 0, sx, cx;
  Ry << cy, 0, sy, 0, 1, 0, -sy, 0, cy;
  Rz << cz, -sz, 0, sz, cz, 0, 0, 0, 1;
  if (dR)
  {
    dRx << 0, 0, 0, 0, -sx, -cx, 0, cx, -sx;
    dRy << -sy, 0, cy, 0, 0, 0, -cy, 0, -sy;
    dRz << -sz, -cz, 0, cz, -sz, 0, 0, 0, 0;
    dR[0] = Rz * dRx * Ry;
    dR[1] = Rz * Rx * dRy;
    dR[2] = dRz * Rx * Ry;
  }
  return Rz * Rx * Ry;
}

} // namespace radgs
} // namespace itk

#endif
