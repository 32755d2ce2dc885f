/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpinePhantomModel.h"

#include "vnl/vnl_inverse.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
namespace spinereg
{
namespace phantom
{
namespace
{
constexpr double kPi = 3.14159265358979323846;

// Per-level dimensions (mm), L1..L5, from typical adult lumbar morphometry
// (vertebral body width/depth/height, disc heights, transverse-process span).
constexpr double kBodyWidth[5] = { 40.0, 42.0, 45.0, 47.0, 50.0 };
constexpr double kBodyDepth[5] = { 30.0, 31.0, 32.0, 33.0, 35.0 };
constexpr double kBodyHeight[5] = { 25.0, 26.0, 27.0, 27.5, 27.0 };
constexpr double kDiscBelow[5] = { 8.0, 9.0, 9.5, 10.0, 9.0 };
constexpr double kDiscAboveL1 = 7.0;
constexpr double kTransverseTip[5] = { 34.0, 38.0, 43.0, 42.0, 44.0 };

constexpr double kSkinMM = 2.0;
constexpr double kSubcutaneousFatMM = 15.0;

inline double
Clamp01(double x)
{
  return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
}

// Polynomial smooth minimum (fillets of radius ~k between shapes).
inline double
SmoothMin(double a, double b, double k)
{
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

Primitive
MakeCapsule(const Vec3 & a, const Vec3 & b, double r)
{
  Primitive p;
  p.Kind = Primitive::Capsule;
  p.A = a;
  for (unsigned d = 0; d < 3; ++d)
  {
    p.AB[d] = b[d] - a[d];
  }
  const double l2 = p.AB[0] * p.AB[0] + p.AB[1] * p.AB[1] + p.AB[2] * p.AB[2];
  p.InvLength2 = l2 > 0.0 ? 1.0 / l2 : 0.0;
  p.Radius = r;
  for (unsigned d = 0; d < 3; ++d)
  {
    p.BoundCentre[d] = a[d] + 0.5 * p.AB[d];
  }
  p.BoundRadius = 0.5 * std::sqrt(l2) + r;
  return p;
}

// A rounded box whose second axis runs from a to b (length |b-a| plus the
// rounding), first axis horizontal, third as close to z as possible.
Primitive
MakeBoxAlong(const Vec3 & a, const Vec3 & b, double halfWidth, double halfHeight, double rounding)
{
  Primitive p;
  p.Kind = Primitive::RoundedBox;
  Vec3   e2{ b[0] - a[0], b[1] - a[1], b[2] - a[2] };
  double l = std::sqrt(e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]);
  for (auto & c : e2)
  {
    c /= l;
  }
  // e3: z made orthogonal to e2.
  Vec3         e3{ -e2[2] * e2[0], -e2[2] * e2[1], 1.0 - e2[2] * e2[2] };
  const double n3 = std::sqrt(e3[0] * e3[0] + e3[1] * e3[1] + e3[2] * e3[2]);
  for (auto & c : e3)
  {
    c /= n3;
  }
  const Vec3 e1{ e2[1] * e3[2] - e2[2] * e3[1], e2[2] * e3[0] - e2[0] * e3[2], e2[0] * e3[1] - e2[1] * e3[0] };
  for (unsigned d = 0; d < 3; ++d)
  {
    p.A[d] = 0.5 * (a[d] + b[d]);
    p.Axes[0 + d] = e1[d];
    p.Axes[3 + d] = e2[d];
    p.Axes[6 + d] = e3[d];
  }
  p.Radius = rounding;
  p.Half = { std::max(halfWidth - rounding, 0.0), std::max(0.5 * l, 0.0), std::max(halfHeight - rounding, 0.0) };
  p.BoundCentre = p.A;
  p.BoundRadius = std::sqrt(p.Half[0] * p.Half[0] + p.Half[1] * p.Half[1] + p.Half[2] * p.Half[2]) + rounding;
  return p;
}

Primitive
MakeBox(const Vec3 & centre, const Vec3 & half, double rounding)
{
  Primitive p;
  p.Kind = Primitive::RoundedBox;
  p.A = centre;
  p.Axes = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
  p.Radius = rounding;
  for (unsigned d = 0; d < 3; ++d)
  {
    p.Half[d] = std::max(half[d] - rounding, 0.0);
  }
  p.BoundCentre = centre;
  p.BoundRadius = std::sqrt(p.Half[0] * p.Half[0] + p.Half[1] * p.Half[1] + p.Half[2] * p.Half[2]) + rounding;
  return p;
}

inline double
EvaluatePrimitive(const Primitive & p, const double q[3])
{
  const double dx = q[0] - p.A[0];
  const double dy = q[1] - p.A[1];
  const double dz = q[2] - p.A[2];
  if (p.Kind == Primitive::Capsule)
  {
    const double t = Clamp01((dx * p.AB[0] + dy * p.AB[1] + dz * p.AB[2]) * p.InvLength2);
    const double ex = dx - t * p.AB[0];
    const double ey = dy - t * p.AB[1];
    const double ez = dz - t * p.AB[2];
    return std::sqrt(ex * ex + ey * ey + ez * ez) - p.Radius;
  }
  double outside = 0.0;
  double inside = -std::numeric_limits<double>::max();
  for (unsigned a = 0; a < 3; ++a)
  {
    const double c = std::abs(dx * p.Axes[3 * a] + dy * p.Axes[3 * a + 1] + dz * p.Axes[3 * a + 2]) - p.Half[a];
    if (c > 0.0)
    {
      outside += c * c;
    }
    inside = std::max(inside, c);
  }
  return std::sqrt(outside) + std::min(inside, 0.0) - p.Radius;
}

// Vertebral body: an elliptic cylinder with a concave waist and rounded rims.
inline double
EvaluateBody(const VertebraModel & v, const double q[3])
{
  const double zn = std::min(std::abs(q[2]) / v.HalfHeight, 1.0);
  const double s = 1.0 - v.Waist * (1.0 - zn * zn);
  const double a = v.SemiAxisX * s;
  const double b = v.SemiAxisY * s;
  const double ex = q[0] / a;
  const double ey = q[1] / b;
  const double r = std::sqrt(ex * ex + ey * ey);
  double       dr;
  if (r > 1e-6)
  {
    // First-order distance to the ellipse: (r - 1) / |grad r|.
    const double gx = ex / a;
    const double gy = ey / b;
    const double g = std::sqrt(gx * gx + gy * gy) / r;
    dr = (r - 1.0) / g;
  }
  else
  {
    dr = -std::min(a, b);
  }
  const double dz = std::abs(q[2]) - v.HalfHeight;
  const double rr = v.RimRounding;
  const double u = dr + rr;
  const double w = dz + rr;
  const double outside = std::sqrt(std::max(u, 0.0) * std::max(u, 0.0) + std::max(w, 0.0) * std::max(w, 0.0));
  return outside + std::min(std::max(u, w), 0.0) - rr;
}

Affine
ComposeAffine(const Affine & a, const Affine & b) // a o b
{
  Affine out{};
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
    }
    out[9 + r] = a[3 * r] * b[9] + a[3 * r + 1] * b[10] + a[3 * r + 2] * b[11] + a[9 + r];
  }
  return out;
}

Affine
InvertRigidAffine(const Affine & a) // orthonormal M
{
  Affine out{};
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      out[3 * r + c] = a[3 * c + r];
    }
  }
  for (unsigned r = 0; r < 3; ++r)
  {
    out[9 + r] = -(out[3 * r] * a[9] + out[3 * r + 1] * a[10] + out[3 * r + 2] * a[11]);
  }
  return out;
}

Affine
RotationX(double angle)
{
  const double c = std::cos(angle);
  const double s = std::sin(angle);
  return Affine{ 1, 0, 0, 0, c, -s, 0, s, c, 0, 0, 0 };
}

} // namespace

Affine
AffineFromTransform(const Transform<double, 3, 3> * t)
{
  Affine       out{};
  const auto * m = dynamic_cast<const MatrixOffsetTransformBase<double, 3, 3> *>(t);
  if (!m)
  {
    itkGenericExceptionMacro(<< "phantom poses must be matrix-offset (rigid) transforms");
  }
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      out[3 * r + c] = m->GetMatrix()(r, c);
    }
    out[9 + r] = m->GetOffset()[r];
  }
  return out;
}

Model
BuildModel(int                           firstLabel,
           int                           lastLabel,
           double                        curvatureDegrees,
           double                        shellMM,
           const std::map<int, Affine> & perturbations)
{
  Model        model;
  const int    n = lastLabel - firstLabel + 1;
  const double C = curvatureDegrees * kPi / 180.0;
  model.Shell = shellMM;
  // Chain of frames (local -> CT before centring): rotation about x.
  std::vector<Affine> chain(n);
  std::vector<double> theta(n);
  for (int k = 0; k < n; ++k)
  {
    theta[k] = n > 1 ? C * (static_cast<double>(k) / (n - 1) - 0.5) : 0.0;
  }
  double c[3] = { 0.0, 0.0, 0.0 };
  for (int k = 0; k < n; ++k)
  {
    const int li = firstLabel - 20 + k;
    chain[k] = RotationX(theta[k]);
    if (k > 0)
    {
      const int    lp = li - 1;
      const Affine Rp = RotationX(theta[k - 1]);
      const Affine Rm = RotationX(0.5 * (theta[k - 1] + theta[k]));
      const double down1[3] = { 0.0, 0.0, -0.5 * kBodyHeight[lp] };
      const double down2[3] = { 0.0, 0.0, -kDiscBelow[lp] };
      const double down3[3] = { 0.0, 0.0, -0.5 * kBodyHeight[li] };
      double       a[3], b[3], d[3];
      ApplyAffine(Rp, down1, a);
      ApplyAffine(Rm, down2, b);
      ApplyAffine(chain[k], down3, d);
      for (unsigned j = 0; j < 3; ++j)
      {
        c[j] += a[j] + b[j] + d[j];
      }
    }
    for (unsigned j = 0; j < 3; ++j)
    {
      chain[k][9 + j] = c[j];
    }
  }
  // Centre the spine on the origin.
  double mean[3] = { 0.0, 0.0, 0.0 };
  for (int k = 0; k < n; ++k)
  {
    for (unsigned j = 0; j < 3; ++j)
    {
      mean[j] += chain[k][9 + j] / n;
    }
  }
  for (int k = 0; k < n; ++k)
  {
    for (unsigned j = 0; j < 3; ++j)
    {
      chain[k][9 + j] -= mean[j];
    }
  }

  for (int k = 0; k < n; ++k)
  {
    VertebraModel v;
    const int     li = firstLabel - 20 + k;
    v.Label = firstLabel + k;
    v.SemiAxisX = 0.5 * kBodyWidth[li];
    v.SemiAxisY = 0.5 * kBodyDepth[li];
    v.HalfHeight = 0.5 * kBodyHeight[li];
    v.Waist = 0.07;
    v.RimRounding = 2.0;
    const double D2 = v.SemiAxisY;
    const double H2 = v.HalfHeight;
    const double discAbove = li == 0 ? kDiscAboveL1 : kDiscBelow[li - 1];
    const double discBelow = kDiscBelow[li];
    const double rp = 3.5 + 0.7 * li;                   // pedicle half width
    const double px = 11.5 + rp;                        // pedicle centre (lateral)
    const double pxBelow = 11.5 + 3.5 + 0.7 * (li + 1); // the level below's pedicle
    const double zp = 0.18 * kBodyHeight[li];           // pedicle height
    const double spinousLength = 26.0 + 2.0 * (li == 4 ? 1 : li);
    const double tip = kTransverseTip[li];
    const double rTransverse = li == 4 ? 4.0 : 3.2;
    const double rSAP = 3.0;
    const double rIAP = 2.6;
    const double facetGap = 0.7;
    const double xIAP = pxBelow + 4.0 - (rSAP + rIAP + facetGap);
    const double yFacet = D2 + 13.0;
    for (const double s : { -1.0, 1.0 })
    {
      // Pedicle: from inside the body back to the lamina junction.
      v.Posterior.push_back(MakeBox({ s * px, D2 + 2.0, zp }, { rp, 8.0, std::min(1.5 * rp, 7.5) }, 0.9 * rp));
      // Lamina: a plate from the pedicle to the midline.
      v.Posterior.push_back(MakeBoxAlong({ s * px, D2 + 10.0, zp - 2.0 }, { 0.0, D2 + 19.0, zp - 5.0 }, 2.8, 7.0, 2.0));
      // Transverse process.
      v.Posterior.push_back(
        MakeCapsule({ s * (px + 0.5 * rp), D2 + 6.0, zp }, { s * tip, D2 + 3.0, zp + 1.0 }, rTransverse));
      // Superior articular process: up from the pedicle, vertical facet part.
      v.Posterior.push_back(MakeCapsule({ s * px, D2 + 6.0, zp }, { s * (px + 4.0), yFacet, zp + 4.0 }, rSAP));
      v.Posterior.push_back(MakeCapsule(
        { s * (px + 4.0), yFacet, zp + 4.0 }, { s * (px + 4.0), yFacet, H2 + 0.5 * discAbove + 5.0 }, rSAP));
      // Inferior articular process: down from the lamina, medial to the
      // superior process of the level below, `facetGap` mm apart.
      v.Posterior.push_back(MakeCapsule({ s * 6.0, D2 + 18.0, zp - 5.0 }, { s * xIAP, yFacet, zp - 8.0 }, rIAP));
      v.Posterior.push_back(
        MakeCapsule({ s * xIAP, yFacet, zp - 8.0 }, { s * xIAP, yFacet, -(H2 + 0.5 * discBelow + 1.0) }, rIAP));
    }
    // Spinous process: a plate sloping 15 degrees downwards.
    const double slope = std::tan(15.0 * kPi / 180.0);
    v.Posterior.push_back(MakeBoxAlong({ 0.0, D2 + 17.0, zp - 5.0 },
                                       { 0.0, D2 + 17.0 + spinousLength, zp - 5.0 - slope * spinousLength },
                                       3.0,
                                       8.0,
                                       2.5));
    v.LocalLower = { -(tip + rTransverse + 2.0), -(D2 + 3.0), -(H2 + 0.5 * discBelow + 5.0 + rIAP + 2.0) };
    v.LocalUpper = { tip + rTransverse + 2.0,
                     D2 + 17.0 + spinousLength + 8.0,
                     H2 + 0.5 * discAbove + 5.0 + rSAP + 2.0 };
    v.DiscBelow = discBelow;

    // Local -> CT, with the optional perturbation.
    Affine     l2c = chain[k];
    const auto pit = perturbations.find(v.Label);
    if (pit != perturbations.end())
    {
      l2c = ComposeAffine(pit->second, l2c);
    }
    v.LocalToCT = l2c;
    v.CTToLocal = InvertRigidAffine(l2c);
    model.Vertebrae.push_back(v);
  }

  // Soft-tissue centreline, from the unperturbed chain: a table over z (1 mm).
  double zmin = std::numeric_limits<double>::max();
  double zmax = -zmin;
  for (int k = 0; k < n; ++k)
  {
    zmin = std::min(zmin, chain[k][11]);
    zmax = std::max(zmax, chain[k][11]);
  }
  model.SpineZMin = zmin - 0.5 * kBodyHeight[lastLabel - 20] - kDiscBelow[lastLabel - 20];
  model.SpineZMax =
    zmax + 0.5 * kBodyHeight[firstLabel - 20] + (firstLabel == 20 ? kDiscAboveL1 : kDiscBelow[firstLabel - 21]);
  model.TableZ0 = std::floor(zmin - 400.0);
  const int nt = static_cast<int>(std::ceil(zmax + 400.0 - model.TableZ0)) + 1;
  model.Centreline.resize(nt);
  for (int t = 0; t < nt; ++t)
  {
    const double z = model.TableZ0 + t;
    // chain is ordered superior (high z) to inferior.
    int k = 0;
    while (k + 1 < n && chain[k + 1][11] > z)
    {
      ++k;
    }
    double w = 0.0;
    int    k2 = k;
    if (n > 1 && k + 1 < n && z <= chain[k][11])
    {
      k2 = k + 1;
      const double dz = chain[k][11] - chain[k2][11];
      w = dz > 0 ? Clamp01((chain[k][11] - z) / dz) : 0.0;
    }
    const int          la = firstLabel - 20 + k;
    const int          lb = firstLabel - 20 + k2;
    CentrelineSample & cs = model.Centreline[t];
    cs.X = (1 - w) * chain[k][9] + w * chain[k2][9];
    cs.Y = (1 - w) * chain[k][10] + w * chain[k2][10];
    cs.HalfDepth = 0.5 * ((1 - w) * kBodyDepth[la] + w * kBodyDepth[lb]);
    cs.HalfWidth = 0.5 * ((1 - w) * kBodyWidth[la] + w * kBodyWidth[lb]);
    cs.Fraction = ((1 - w) * la + w * lb) / 4.0;
  }
  return model;
}

const CentrelineSample &
Model::CentrelineAt(double z) const
{
  const double t = std::round(z - TableZ0);
  const long   i = std::min<long>(std::max<long>(static_cast<long>(t), 0), static_cast<long>(Centreline.size()) - 1);
  return Centreline[i];
}

Tissue
EvaluateSoftTissue(const Model & model, const double s[3])
{
  const double dy0 = s[1] - kOutlineY;
  const double ex = s[0] / kOutlineA;
  const double ey = dy0 / kOutlineB;
  const double r = std::sqrt(ex * ex + ey * ey);
  if (r >= 1.0)
  {
    return Tissue::Air;
  }
  if (r > 1e-6)
  {
    const double g = std::sqrt((ex / kOutlineA) * (ex / kOutlineA) + (ey / kOutlineB) * (ey / kOutlineB)) / r;
    const double depth = (1.0 - r) / g;
    if (depth < kSkinMM)
    {
      return Tissue::Skin;
    }
    if (depth < kSkinMM + kSubcutaneousFatMM)
    {
      return Tissue::Fat;
    }
  }
  const CentrelineSample & c = model.CentrelineAt(s[2]);
  const double             dx = s[0] - c.X;
  const double             ax = std::abs(dx);
  const double             dy = s[1] - c.Y;
  // Spinal canal (CSF), behind the vertebral bodies.
  {
    const double u = dx / 10.0;
    const double w = (dy - (c.HalfDepth + 9.0)) / 7.5;
    if (u * u + w * w <= 1.0)
    {
      return Tissue::CerebrospinalFluid;
    }
  }
  // Erector spinae (with multifidus), either side of the spinous processes.
  {
    const double u = (ax - 27.0) / 22.0;
    const double w = (dy - (c.HalfDepth + 33.0)) / 19.0;
    if (u * u + w * w <= 1.0)
    {
      return Tissue::Muscle;
    }
  }
  // Psoas, anterolateral to the bodies, growing towards L5.
  {
    const double u = (ax - (c.HalfWidth + 10.0)) / (9.0 + 5.0 * c.Fraction);
    const double w = (dy - 4.0) / (11.0 + 4.0 * c.Fraction);
    if (u * u + w * w <= 1.0)
    {
      return Tissue::Muscle;
    }
  }
  // Fat around the posterior elements, between the muscles.
  if (dy > c.HalfDepth && ax < 55.0)
  {
    return Tissue::Fat;
  }
  return Tissue::SoftTissue;
}

double
EvaluateVertebraDistance(const VertebraModel & v, const double q[3])
{
  // Exact where the result is below kCap; otherwise some value above kCap
  // (only the sign and the shell matter). Primitives whose bounding sphere is
  // too far to change the smooth union are skipped.
  constexpr double kBlend = 2.0;
  constexpr double kCap = 2.0;
  const double     body = EvaluateBody(v, q);
  if (body <= -3.0 * kBlend)
  {
    return body; // deep inside the body: cancellous whatever else is near
  }
  double d = std::numeric_limits<double>::max();
  for (const auto & p : v.Posterior)
  {
    const double bx = q[0] - p.BoundCentre[0];
    const double by = q[1] - p.BoundCentre[1];
    const double bz = q[2] - p.BoundCentre[2];
    const double lowerBound = std::sqrt(bx * bx + by * by + bz * bz) - p.BoundRadius;
    if (lowerBound >= std::min(d, kCap) + kBlend)
    {
      continue;
    }
    const double e = EvaluatePrimitive(p, q);
    d = d == std::numeric_limits<double>::max() ? e : SmoothMin(d, e, kBlend);
  }
  if (d == std::numeric_limits<double>::max())
  {
    return body;
  }
  return SmoothMin(d, body, 1.5);
}

Placement
MakePlacement(const Model &               model,
              const Affine &              gridToSoft,
              const std::vector<Affine> & gridToVertebraCT,
              const ImageBase<3> *        grid)
{
  Placement pl;
  pl.Soft = gridToSoft;
  const auto region = grid->GetLargestPossibleRegion();
  const auto size = region.GetSize();
  const auto start = region.GetIndex();
  // index -> physical
  Affine i2p{};
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      i2p[3 * r + c] = grid->GetDirection()(r, c) * grid->GetSpacing()[c];
    }
    i2p[9 + r] = grid->GetOrigin()[r];
  }
  // physical -> index (general inverse of the 3x3)
  vnl_matrix_fixed<double, 3, 3> M;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      M(r, c) = i2p[3 * r + c];
    }
  }
  const vnl_matrix_fixed<double, 3, 3> Mi = vnl_inverse(M);
  pl.IndexToPhysical = i2p;
  for (unsigned k = 0; k < model.Vertebrae.size(); ++k)
  {
    const VertebraModel & v = model.Vertebrae[k];
    pl.Vertebra.push_back(ComposeAffine(v.CTToLocal, gridToVertebraCT[k]));
    // grid physical -> local is rigid; its inverse takes the local box corners to the grid.
    const Affine        l2g = InvertRigidAffine(pl.Vertebra.back());
    std::array<long, 6> box{ { std::numeric_limits<long>::max(),
                               std::numeric_limits<long>::max(),
                               std::numeric_limits<long>::max(),
                               std::numeric_limits<long>::min(),
                               std::numeric_limits<long>::min(),
                               std::numeric_limits<long>::min() } };
    for (unsigned corner = 0; corner < 8; ++corner)
    {
      const double q[3] = { (corner & 1) ? v.LocalUpper[0] : v.LocalLower[0],
                            (corner & 2) ? v.LocalUpper[1] : v.LocalLower[1],
                            (corner & 4) ? v.LocalUpper[2] : v.LocalLower[2] };
      double p[3];
      ApplyAffine(l2g, q, p);
      for (unsigned r = 0; r < 3; ++r)
      {
        const double ci = Mi(r, 0) * (p[0] - i2p[9]) + Mi(r, 1) * (p[1] - i2p[10]) + Mi(r, 2) * (p[2] - i2p[11]);
        box[r] = std::min(box[r], static_cast<long>(std::floor(ci)) - 1);
        box[3 + r] = std::max(box[3 + r], static_cast<long>(std::ceil(ci)) + 1);
      }
    }
    for (unsigned r = 0; r < 3; ++r)
    {
      box[r] = std::max<long>(box[r], start[r]);
      box[3 + r] = std::min<long>(box[3 + r], start[r] + static_cast<long>(size[r]) - 1);
    }
    pl.Box.push_back(box);
  }
  return pl;
}

Sample
EvaluateSample(const Model & model, const Placement & pl, const double p[3], const long idx[3])
{
  constexpr unsigned kMax = 5;
  double             q[kMax][3];
  bool               have[kMax] = { false, false, false, false, false };
  double             best = std::numeric_limits<double>::max();
  int                bestK = -1;
  const unsigned     n = static_cast<unsigned>(model.Vertebrae.size());
  for (unsigned k = 0; k < n; ++k)
  {
    const auto & b = pl.Box[k];
    if (idx[0] < b[0] || idx[0] > b[3] || idx[1] < b[1] || idx[1] > b[4] || idx[2] < b[2] || idx[2] > b[5])
    {
      continue;
    }
    ApplyAffine(pl.Vertebra[k], p, q[k]);
    const VertebraModel & v = model.Vertebrae[k];
    if (q[k][0] < v.LocalLower[0] || q[k][0] > v.LocalUpper[0] || q[k][1] < v.LocalLower[1] ||
        q[k][1] > v.LocalUpper[1] || q[k][2] < v.LocalLower[2] || q[k][2] > v.LocalUpper[2])
    {
      continue;
    }
    have[k] = true;
    const double d = EvaluateVertebraDistance(v, q[k]);
    if (d < best)
    {
      best = d;
      bestK = static_cast<int>(k);
    }
  }
  Sample out;
  if (bestK >= 0 && best <= 0.0)
  {
    out.Label = static_cast<unsigned char>(model.Vertebrae[bestK].Label);
    out.Class = best > -model.Shell ? Tissue::CorticalBone : Tissue::CancellousBone;
    return out;
  }
  // Discs between neighbouring endplates.
  for (unsigned k = 0; k + 1 < n; ++k)
  {
    if (!have[k] || !have[k + 1])
    {
      continue;
    }
    const VertebraModel & up = model.Vertebrae[k];
    const VertebraModel & lo = model.Vertebrae[k + 1];
    if (q[k][2] > -up.HalfHeight + 0.5 || q[k + 1][2] < lo.HalfHeight - 0.5)
    {
      continue;
    }
    const double xm = 0.5 * (q[k][0] + q[k + 1][0]);
    const double ym = 0.5 * (q[k][1] + q[k + 1][1]);
    const double a = 0.49 * (up.SemiAxisX + lo.SemiAxisX);
    const double b = 0.49 * (up.SemiAxisY + lo.SemiAxisY);
    const double r2 = (xm / a) * (xm / a) + (ym / b) * (ym / b);
    if (r2 <= 1.0)
    {
      out.Class = r2 < 0.3 ? Tissue::DiscNucleus : Tissue::DiscAnnulus;
      return out;
    }
  }
  double s[3];
  ApplyAffine(pl.Soft, p, s);
  out.Class = EvaluateSoftTissue(model, s);
  return out;
}

} // namespace phantom
} // namespace spinereg
} // namespace itk
