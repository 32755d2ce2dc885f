/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkBiomechanicalConstraintTerm.h"

#include "itkSpineRegLabelUtilities.h"

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>

namespace itk
{
namespace
{
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat36 = Eigen::Matrix<double, 3, 6>;

constexpr double kPi = 3.14159265358979323846;

Mat3
Skew(const Vec3 & v)
{
  Mat3 s;
  s << 0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0;
  return s;
}

Vec3
Vee(const Mat3 & s)
{
  // The axial vector of the antisymmetric part.
  return Vec3(0.5 * (s(2, 1) - s(1, 2)), 0.5 * (s(0, 2) - s(2, 0)), 0.5 * (s(1, 0) - s(0, 1)));
}

/** Rotation vector (axis * angle) of a rotation matrix. */
Vec3
LogSO3(const Mat3 & a)
{
  const double c = std::max(-1.0, std::min(1.0, 0.5 * (a.trace() - 1.0)));
  const double theta = std::acos(c);
  const Vec3   v = Vee(a); // sin(theta) * axis
  if (theta < 1e-7)
  {
    return v;
  }
  if (kPi - theta < 1e-6)
  {
    // Near pi: the axis from the symmetric part.
    const Mat3   b = 0.5 * (a + Mat3::Identity());
    Eigen::Index k;
    b.diagonal().maxCoeff(&k);
    Vec3 axis = b.col(k) / std::sqrt(std::max(1e-300, b(k, k)));
    return theta * axis.normalized();
  }
  return (theta / std::sin(theta)) * v;
}

/** Inverse of the left Jacobian of SO(3): log(exp([d]) A) = log(A) + Jl^-1 d + O(d^2). */
Mat3
InverseLeftJacobian(const Vec3 & r)
{
  const double theta = r.norm();
  const Mat3   s = Skew(r);
  double       c;
  if (theta < 1e-5)
  {
    c = 1.0 / 12.0 + theta * theta / 720.0;
  }
  else
  {
    c = 1.0 / (theta * theta) - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta));
  }
  return Mat3::Identity() - 0.5 * s + c * s * s;
}

/** ITK Euler3D (ZXY: R = Rz Rx Ry) and its derivatives with respect to the three angles. */
void
EulerZXY(double ax, double ay, double az, Mat3 & r, Mat3 d[3])
{
  const double cx = std::cos(ax), sx = std::sin(ax), cy = std::cos(ay), sy = std::sin(ay), cz = std::cos(az),
               sz = std::sin(az);
  Mat3 rx, ry, rz, drx, dry, drz;
  rx << 1, 0, 0, 0, cx, -sx, 0, sx, cx;
  ry << cy, 0, sy, 0, 1, 0, -sy, 0, cy;
  rz << cz, -sz, 0, sz, cz, 0, 0, 0, 1;
  drx << 0, 0, 0, 0, -sx, -cx, 0, cx, -sx;
  dry << -sy, 0, cy, 0, 0, 0, -cy, 0, -sy;
  drz << -sz, -cz, 0, cz, -sz, 0, 0, 0, 0;
  r = rz * rx * ry;
  d[0] = rz * drx * ry;
  d[1] = rz * rx * dry;
  d[2] = drz * rx * ry;
}

struct BlockPose
{
  Mat3                                 R;
  Vec3                                 o; // S T(p) = R p + o (S: the rest shape's map, or the identity)
  Mat3                                 dR[3];
  Mat3                                 RS; // S's rotation: d(S T(p)) = RS dT(p)
  const spinereg::RigidTransformType * T;
};

/** The pose of block transform t, composed with the rest shape's map s (null: the identity). */
BlockPose
MakePose(const spinereg::RigidTransformType * t, const spinereg::RigidTransformType * s)
{
  BlockPose b;
  b.T = t;
  const auto & p = t->GetParameters();
  EulerZXY(p[0], p[1], p[2], b.R, b.dR);
  const auto m = t->GetMatrix();
  // Guard against a transform whose Euler order is not ZXY.
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      if (std::abs(m(i, j) - b.R(i, j)) > 1e-9)
      {
        itkGenericExceptionMacro(
          << "biomechanical term: the block transforms must use ITK's default Euler order (ZXY)");
      }
    }
  }
  const auto off = t->GetOffset();
  b.o = Vec3(off[0], off[1], off[2]);
  b.RS.setIdentity();
  if (s)
  {
    const auto sm = s->GetMatrix();
    const auto so = s->GetOffset();
    for (int i = 0; i < 3; ++i)
    {
      for (int j = 0; j < 3; ++j)
      {
        b.RS(i, j) = sm(i, j);
      }
    }
    b.R = b.RS * b.R;
    b.o = b.RS * b.o + Vec3(so[0], so[1], so[2]);
    for (auto & d : b.dR)
    {
      d = b.RS * d;
    }
  }
  return b;
}

Mat6
ToEigen(const BiomechanicalConstraintTerm::StiffnessMatrixType & k)
{
  Mat6 m;
  for (int i = 0; i < 6; ++i)
  {
    for (int j = 0; j < 6; ++j)
    {
      m(i, j) = k(i, j);
    }
  }
  return m;
}

Vec3
ToVec(const BiomechanicalConstraintTerm::PointType & p)
{
  return Vec3(p[0], p[1], p[2]);
}

/** x of one pair and, if wanted, dx/dtheta_i and dx/dtheta_j (6x6 each). */
Vec6
PairMotion(const BlockPose & bi, const BlockPose & bj, const Vec3 & r, const Vec3 & deltaT, Mat6 * dxi, Mat6 * dxj)
{
  const Mat3 A = bi.R * bj.R.transpose();
  const Vec3 q = bj.R.transpose() * (r - bj.o);
  const Vec3 Q = bi.R * q + bi.o;
  Vec6       x;
  x.head<3>() = Q - r - deltaT;
  const Vec3 rv = LogSO3(A);
  x.tail<3>() = rv;
  if (dxi && dxj)
  {
    dxi->setZero();
    dxj->setZero();
    spinereg::RigidTransformType::InputPointType qp;
    for (int d = 0; d < 3; ++d)
    {
      qp[d] = q[d];
    }
    spinereg::RigidTransformType::JacobianType ji, jj;
    bi.T->ComputeJacobianWithRespectToParameters(qp, ji);
    bj.T->ComputeJacobianWithRespectToParameters(qp, jj);
    Mat36 Ji, Jj;
    for (int a = 0; a < 3; ++a)
    {
      for (int b = 0; b < 6; ++b)
      {
        Ji(a, b) = ji(a, b);
        Jj(a, b) = jj(a, b);
      }
    }
    // Translation rows: dQ/dtheta_i = S_i J_i(q); dQ/dtheta_j = -A S_j J_j(q) (from S_j T_j(q) = r).
    dxi->topRows<3>() = bi.RS * Ji;
    dxj->topRows<3>() = -A * bj.RS * Jj;
    // Rotation rows: dA A^T = [w]x, d log A = Jl^-1(log A) w.
    const Mat3 jl = InverseLeftJacobian(rv);
    for (int k = 0; k < 3; ++k)
    {
      const Vec3 wi = Vee(bi.dR[k] * bi.R.transpose());
      const Vec3 wj = Vee(bi.R * bj.dR[k].transpose() * A.transpose());
      dxi->block<3, 1>(3, k) = jl * wi;
      dxj->block<3, 1>(3, k) = jl * wj;
    }
  }
  return x;
}
} // namespace

BiomechanicalConstraintTerm::StiffnessMatrixType
BiomechanicalConstraintTerm::GetDefaultStiffness()
{
  // Gardner-Morse & Stokes 2004 order of magnitude, in N/mm and N m/deg, then
  // converted: translations stay (mm), rotations from N m/deg to N mm/rad.
  StiffnessMatrixType k;
  k.Fill(0.0);
  k(0, 0) = 100.0;  // lateral shear, N/mm
  k(1, 1) = 100.0;  // antero-posterior shear, N/mm
  k(2, 2) = 1000.0; // axial compression, N/mm
  StiffnessMatrixType kr;
  kr.Fill(0.0);
  kr(3, 3) = 1.5; // flexion / extension, N m/deg
  kr(4, 4) = 1.5; // lateral bending, N m/deg
  kr(5, 5) = 5.0; // axial torsion, N m/deg
  // The rotational block in N m/deg: lengths in m (1000 mm), angles in deg.
  const auto converted = ConvertStiffnessUnits(kr, 1000.0, 180.0 / kPi);
  for (int i = 3; i < 6; ++i)
  {
    k(i, i) = converted(i, i);
  }
  return k;
}

BiomechanicalConstraintTerm::StiffnessMatrixType
BiomechanicalConstraintTerm::ConvertStiffnessUnits(const StiffnessMatrixType & k,
                                                   double                      mmPerLengthUnit,
                                                   double                      anglesPerRadian)
{
  if (!(mmPerLengthUnit > 0.0) || !(anglesPerRadian > 0.0))
  {
    itkGenericExceptionMacro(<< "stiffness unit conversion: the unit factors must be positive");
  }
  StiffnessMatrixType out;
  for (int i = 0; i < 6; ++i)
  {
    for (int j = 0; j < 6; ++j)
    {
      const bool ti = i < 3, tj = j < 3;
      double     f = 1.0;
      if (ti && tj)
      {
        f = 1.0 / mmPerLengthUnit; // N/L -> N/mm
      }
      else if (ti && !tj)
      {
        f = anglesPerRadian; // N/angle -> N/rad
      }
      else if (!ti && tj)
      {
        f = 1.0; // N L / L = N
      }
      else
      {
        f = mmPerLengthUnit * anglesPerRadian; // N L/angle -> N mm/rad
      }
      out(i, j) = f * k(i, j);
    }
  }
  return out;
}

void
BiomechanicalConstraintTerm::CheckStiffness(const StiffnessMatrixType & k, const std::string & what)
{
  const Mat6 m = ToEigen(k);
  if (!m.allFinite())
  {
    itkGenericExceptionMacro(<< what << ": the stiffness matrix has a non-finite entry");
  }
  const double scale = m.cwiseAbs().maxCoeff();
  if (!(scale > 0.0))
  {
    itkGenericExceptionMacro(<< what << ": the stiffness matrix is zero");
  }
  if ((m - m.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale)
  {
    itkGenericExceptionMacro(<< what << ": the stiffness matrix is not symmetric (in N/mm, N, N mm/rad)");
  }
  Eigen::SelfAdjointEigenSolver<Mat6> es(0.5 * (m + m.transpose()));
  const double                        lo = es.eigenvalues().minCoeff(), hi = es.eigenvalues().maxCoeff();
  if (lo < -1e-9 * std::max(hi, 0.0) || hi <= 0.0)
  {
    itkGenericExceptionMacro(<< what << ": the stiffness matrix is not positive semi-definite (smallest eigenvalue "
                             << lo << ")");
  }
}

std::vector<BiomechanicalConstraintTerm::StiffnessMatrixType>
BiomechanicalConstraintTerm::ReadStiffnessFile(const std::string & fileName, const std::vector<int> & labelsIn)
{
  std::ifstream in(fileName);
  if (!in)
  {
    itkGenericExceptionMacro(<< "cannot read the stiffness file \"" << fileName << "\"");
  }
  std::vector<int> labels = labelsIn;
  std::sort(labels.begin(), labels.end());
  nlohmann::json j;
  try
  {
    in >> j;
  }
  catch (const std::exception & e)
  {
    itkGenericExceptionMacro(<< "stiffness file \"" << fileName << "\" is not valid JSON: " << e.what());
  }
  double L = 1.0, a = 1.0;
  try
  {
    if (j.contains("units"))
    {
      const std::string lu = j["units"].value("length", "mm");
      const std::string au = j["units"].value("angle", "rad");
      if (lu == "mm")
        L = 1.0;
      else if (lu == "m")
        L = 1000.0;
      else
        itkGenericExceptionMacro(<< "unknown length unit \"" << lu << "\" (mm or m)");
      if (au == "rad")
        a = 1.0;
      else if (au == "deg")
        a = 180.0 / kPi;
      else
        itkGenericExceptionMacro(<< "unknown angle unit \"" << au << "\" (rad or deg)");
    }
    auto parse = [&](const nlohmann::json & v, const std::string & what) {
      StiffnessMatrixType k;
      k.Fill(0.0);
      const nlohmann::json * src = &v;
      bool                   diagonal = false;
      if (v.is_object())
      {
        if (v.contains("diagonal"))
        {
          src = &v.at("diagonal");
          diagonal = true;
        }
        else
        {
          src = &v.at("matrix");
        }
      }
      if (diagonal || src->size() == 6)
      {
        if (src->size() != 6)
        {
          itkGenericExceptionMacro(<< what << ": a diagonal needs 6 numbers");
        }
        for (int i = 0; i < 6; ++i)
        {
          k(i, i) = src->at(i).get<double>();
        }
      }
      else
      {
        if (src->size() != 36)
        {
          itkGenericExceptionMacro(<< what << ": a stiffness matrix needs 36 numbers (row-major) or 6 (diagonal)");
        }
        for (int i = 0; i < 36; ++i)
        {
          k(i / 6, i % 6) = src->at(i).get<double>();
        }
      }
      const auto converted = ConvertStiffnessUnits(k, L, a);
      CheckStiffness(converted, what);
      return converted;
    };
    StiffnessMatrixType def = GetDefaultStiffness();
    if (j.contains("default"))
    {
      def = parse(j.at("default"), "\"default\"");
    }
    else if (j.contains("diagonal"))
    {
      def = parse(nlohmann::json{ { "diagonal", j.at("diagonal") } }, "\"diagonal\"");
    }
    // A pair's key: the VerSe names ("L3-L4"), the label values ("22-23"),
    // or, when every registered label is in 1..5 (a lumbar 1..5 map), the
    // lumbar names of those values ("L3-L4" for 3-4).
    const bool lumbarOneToFive =
      !labels.empty() && std::all_of(labels.begin(), labels.end(), [](int l) { return l >= 1 && l <= 5; });
    auto keysOf = [&](int first, int second) {
      std::vector<std::string> keys = { spinereg::VertebraName(first) + "-" + spinereg::VertebraName(second),
                                        std::to_string(first) + "-" + std::to_string(second) };
      if (lumbarOneToFive)
      {
        keys.push_back("L" + std::to_string(first) + "-L" + std::to_string(second));
      }
      return keys;
    };
    const nlohmann::json levels = j.contains("levels") ? j.at("levels") : nlohmann::json::object();
    if (!levels.is_object())
    {
      itkGenericExceptionMacro(<< "\"levels\" must be an object of pairs such as \"L3-L4\"");
    }
    // Every key names a pair of vertebrae, so that a typo is an error, not the default.
    for (const auto & item : levels.items())
    {
      const std::string & key = item.key();
      const size_t        dash = key.find('-');
      auto                isVertebra = [](const std::string & part) {
        if (spinereg::VertebraLabelFromName(part) >= 0 || part == "S")
        {
          return true;
        }
        return !part.empty() && part.size() < 4 &&
               std::all_of(part.begin(), part.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
      };
      if (dash == std::string::npos || !isVertebra(key.substr(0, dash)) || !isVertebra(key.substr(dash + 1)))
      {
        itkGenericExceptionMacro(<< "level \"" << key
                                 << "\" is not a pair of vertebra names (\"L3-L4\") or label values (\"22-23\")");
      }
    }
    std::vector<StiffnessMatrixType> out;
    std::string                      pairs;
    size_t                           matched = 0;
    for (size_t p = 0; p + 1 < labels.size(); ++p)
    {
      const auto keys = keysOf(labels[p], labels[p + 1]);
      pairs += (pairs.empty() ? "" : ", ") + (lumbarOneToFive ? keys.back() : keys.front());
      const auto found =
        std::find_if(keys.begin(), keys.end(), [&](const std::string & k) { return levels.contains(k); });
      if (found != keys.end())
      {
        out.push_back(parse(levels.at(*found), "level " + *found));
        ++matched;
      }
      else
      {
        out.push_back(def);
      }
    }
    if (!levels.empty() && matched == 0)
    {
      itkGenericExceptionMacro(<< "none of its \"levels\" is a pair of the registered vertebrae (" << pairs << ")");
    }
    return out;
  }
  catch (const ExceptionObject & e)
  {
    itkGenericExceptionMacro(<< "stiffness file \"" << fileName << "\": " << e.GetDescription());
  }
  catch (const std::exception & e)
  {
    itkGenericExceptionMacro(<< "stiffness file \"" << fileName << "\": " << e.what());
  }
}

unsigned int
BiomechanicalConstraintTerm::GetNumberOfPairs() const
{
  return m_Parameterization && m_Parameterization->GetNumberOfBlocks() > 0 ? m_Parameterization->GetNumberOfBlocks() - 1
                                                                           : 0;
}

const spinereg::RigidTransformType *
BiomechanicalConstraintTerm::RestShape(unsigned int block) const
{
  return m_RestShape.empty() ? nullptr : m_RestShape[block].GetPointer();
}

const BiomechanicalConstraintTerm::StiffnessMatrixType &
BiomechanicalConstraintTerm::PairStiffness(unsigned int pair) const
{
  return m_Stiffness.empty() ? m_DefaultStiffness : m_Stiffness[pair];
}

void
BiomechanicalConstraintTerm::Initialize()
{
  m_Initialized = false;
  if (!m_Parameterization || m_Parameterization->GetNumberOfBlocks() == 0)
  {
    itkExceptionMacro(<< "biomechanical term: no per-vertebra parameterisation (or no block)");
  }
  const unsigned n = m_Parameterization->GetNumberOfBlocks();
  if (m_Centers.size() != n)
  {
    itkExceptionMacro(<< "biomechanical term: " << m_Centers.size() << " centres for " << n << " vertebrae");
  }
  for (const auto & c : m_Centers)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      if (!std::isfinite(c[d]))
      {
        itkExceptionMacro(<< "biomechanical term: a vertebra centre is not finite");
      }
    }
  }
  if (!m_RestShape.empty() && m_RestShape.size() != n)
  {
    itkExceptionMacro(<< "biomechanical term: " << m_RestShape.size() << " rest-shape transforms for " << n
                      << " vertebrae");
  }
  m_RestCenters = m_Centers;
  for (size_t b = 0; b < m_RestShape.size(); ++b)
  {
    if (!m_RestShape[b])
    {
      itkExceptionMacro(<< "biomechanical term: rest-shape transform " << b << " is null");
    }
    const auto & m = m_RestShape[b]->GetMatrix();
    const auto & o = m_RestShape[b]->GetOffset();
    for (unsigned i = 0; i < 3; ++i)
    {
      if (!std::isfinite(o[i]) || !std::isfinite(m(i, 0)) || !std::isfinite(m(i, 1)) || !std::isfinite(m(i, 2)))
      {
        itkExceptionMacro(<< "biomechanical term: rest-shape transform " << b << " is not finite");
      }
    }
    m_RestCenters[b] = m_RestShape[b]->TransformPoint(m_Centers[b]);
  }
  if (!m_Stiffness.empty() && m_Stiffness.size() != n - 1)
  {
    itkExceptionMacro(<< "biomechanical term: " << m_Stiffness.size() << " stiffness matrices for " << n - 1
                      << " pairs of adjacent vertebrae");
  }
  if (!(m_NormalisingTranslationMM > 0.0) || !(m_NormalisingRotationDegrees > 0.0))
  {
    itkExceptionMacro(<< "biomechanical term: the normalising displacement must be positive");
  }
  m_DefaultStiffness = GetDefaultStiffness();
  Vec6         xmax;
  const double rr = m_NormalisingRotationDegrees * kPi / 180.0;
  xmax << m_NormalisingTranslationMM, m_NormalisingTranslationMM, m_NormalisingTranslationMM, rr, rr, rr;
  m_UMax.clear();
  for (unsigned p = 0; p + 1 < n; ++p)
  {
    const auto & k = PairStiffness(p);
    CheckStiffness(k, "biomechanical term, pair " + std::to_string(p));
    const double u = 0.5 * xmax.dot(ToEigen(k) * xmax);
    if (!(u > 0.0))
    {
      itkExceptionMacro(<< "biomechanical term: the normalising energy of pair " << p << " is not positive");
    }
    m_UMax.push_back(u);
  }
  m_Initialized = true;
}

void
BiomechanicalConstraintTerm::CheckReady() const
{
  if (!m_Initialized || !m_Parameterization || m_UMax.size() + 1 != m_Parameterization->GetNumberOfBlocks())
  {
    itkExceptionMacro(<< "biomechanical term: Initialize() has not been called (or the blocks changed)");
  }
}

namespace
{
void
PairGeometry(const std::vector<BiomechanicalConstraintTerm::PointType> & centers,
             unsigned                                                    p,
             BiomechanicalConstraintTerm::RestPoseEnum                   rest,
             Vec3 &                                                      r,
             Vec3 &                                                      delta)
{
  const Vec3 ci = ToVec(centers[p]), cj = ToVec(centers[p + 1]);
  if (rest == BiomechanicalConstraintTerm::RestPoseEnum::CT)
  {
    r = 0.5 * (ci + cj);
    delta.setZero();
  }
  else
  {
    // x_t = Q(c_j) - c_i - (0, 0, +-|c_j - c_i|) = Q(c_j) - c_j - delta.
    r = cj;
    const double d = (cj - ci).norm();
    const Vec3   restOffset(0.0, 0.0, (cj[2] >= ci[2] ? 1.0 : -1.0) * d);
    delta = restOffset - (cj - ci);
  }
}
} // namespace

BiomechanicalConstraintTerm::MotionVectorType
BiomechanicalConstraintTerm::ComputeRelativeMotion(unsigned int pair) const
{
  CheckReady();
  if (pair >= GetNumberOfPairs())
  {
    itkExceptionMacro(<< "biomechanical term: pair " << pair << " out of range");
  }
  Vec3 r, delta;
  PairGeometry(m_RestCenters, pair, m_RestPose, r, delta);
  const auto       bi = MakePose(m_Parameterization->GetTransform(pair), RestShape(pair));
  const auto       bj = MakePose(m_Parameterization->GetTransform(pair + 1), RestShape(pair + 1));
  const Vec6       x = PairMotion(bi, bj, r, delta, nullptr, nullptr);
  MotionVectorType out;
  for (int i = 0; i < 6; ++i)
  {
    out[i] = x[i];
  }
  return out;
}

double
BiomechanicalConstraintTerm::ComputeNormalizedPairEnergy(unsigned int pair) const
{
  const auto x = ComputeRelativeMotion(pair);
  Vec6       v;
  for (int i = 0; i < 6; ++i)
  {
    v[i] = x[i];
  }
  return 0.5 * v.dot(ToEigen(PairStiffness(pair)) * v) / m_UMax[pair];
}

void
BiomechanicalConstraintTerm::GetValueAndGradient(MeasureType & value, DerivativeType & gradient) const
{
  CheckReady();
  const unsigned n = m_Parameterization->GetNumberOfBlocks();
  gradient.SetSize(6 * n);
  gradient.Fill(0.0);
  value = 0.0;
  if (n < 2)
  {
    return;
  }
  std::vector<BlockPose> poses;
  for (unsigned b = 0; b < n; ++b)
  {
    poses.push_back(MakePose(m_Parameterization->GetTransform(b), RestShape(b)));
  }
  const double w = 1.0 / (n - 1);
  for (unsigned p = 0; p + 1 < n; ++p)
  {
    Vec3 r, delta;
    PairGeometry(m_RestCenters, p, m_RestPose, r, delta);
    Mat6         dxi, dxj;
    const Vec6   x = PairMotion(poses[p], poses[p + 1], r, delta, &dxi, &dxj);
    const Mat6   k = ToEigen(PairStiffness(p));
    const Vec6   kx = k * x;
    const double s = w / m_UMax[p];
    value += s * 0.5 * x.dot(kx);
    const Vec6 gi = dxi.transpose() * kx, gj = dxj.transpose() * kx;
    for (int i = 0; i < 6; ++i)
    {
      gradient[6 * p + i] += s * gi[i];
      gradient[6 * (p + 1) + i] += s * gj[i];
    }
  }
}

BiomechanicalConstraintTerm::MeasureType
BiomechanicalConstraintTerm::GetValue() const
{
  CheckReady();
  const unsigned n = m_Parameterization->GetNumberOfBlocks();
  if (n < 2)
  {
    return 0.0;
  }
  double e = 0.0;
  for (unsigned p = 0; p + 1 < n; ++p)
  {
    e += ComputeNormalizedPairEnergy(p);
  }
  return e / (n - 1);
}

void
BiomechanicalConstraintTerm::GetDerivative(DerivativeType & derivative) const
{
  MeasureType v;
  GetValueAndDerivative(v, derivative);
}

void
BiomechanicalConstraintTerm::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  GetValueAndGradient(value, derivative);
  derivative *= -1.0;
}

LightObject::Pointer
BiomechanicalConstraintTerm::InternalClone() const
{
  Pointer c = Self::New();
  c->m_Parameterization = m_Parameterization ? m_Parameterization->DeepCopy() : nullptr;
  c->m_Centers = m_Centers;
  c->m_RestShape = m_RestShape;
  c->m_RestCenters = m_RestCenters;
  c->m_Stiffness = m_Stiffness;
  c->m_RestPose = m_RestPose;
  c->m_NormalisingTranslationMM = m_NormalisingTranslationMM;
  c->m_NormalisingRotationDegrees = m_NormalisingRotationDegrees;
  c->m_Initialized = m_Initialized;
  c->m_UMax = m_UMax;
  c->m_DefaultStiffness = m_DefaultStiffness;
  return c.GetPointer();
}

void
BiomechanicalConstraintTerm::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "NumberOfPairs: " << GetNumberOfPairs() << std::endl;
  os << indent << "RestPose: " << (m_RestPose == RestPoseEnum::CT ? "CT" : "AxialDistance") << std::endl;
  os << indent << "NormalisingTranslationMM: " << m_NormalisingTranslationMM << std::endl;
  os << indent << "NormalisingRotationDegrees: " << m_NormalisingRotationDegrees << std::endl;
  os << indent << "Stiffness matrices given: " << m_Stiffness.size() << std::endl;
  os << indent << "RestShape: " << (m_RestShape.empty() ? "the CT's" : "given per block") << std::endl;
}
} // namespace itk
