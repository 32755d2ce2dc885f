/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpinePhantomModel_h
#define itkSpinePhantomModel_h

// Private to SpineRegPhantom: the analytic model behind SpinePhantomGenerator.

#include "itkSpinePhantomGenerator.h"
#include "itkMatrixOffsetTransformBase.h"

#include <array>
#include <map>
#include <vector>

namespace itk
{
namespace spinereg
{
namespace phantom
{
using Tissue = SpinePhantomGenerator::Tissue;
using Vec3 = std::array<double, 3>;
/** y = M x + o: M row-major in [0..8], o in [9..11]. */
using Affine = std::array<double, 12>;

// Body outline: an elliptic cylinder around the spine (semi-axes, centre y).
constexpr double kOutlineA = 165.0;
constexpr double kOutlineB = 115.0;
constexpr double kOutlineY = -20.0;

// Affine helpers: 12 numbers, y = M x + o (M row-major in [0..8], o in [9..11]).
inline void
ApplyAffine(const Affine & t, const double x[3], double y[3])
{
  for (unsigned r = 0; r < 3; ++r)
  {
    y[r] = t[3 * r] * x[0] + t[3 * r + 1] * x[1] + t[3 * r + 2] * x[2] + t[9 + r];
  }
}

inline Affine
IdentityAffine()
{
  return Affine{ 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0 };
}

/** A signed-distance primitive in a vertebra's frame. */
struct Primitive
{
  enum KindType
  {
    Capsule,
    RoundedBox
  };
  KindType              Kind{ Capsule };
  Vec3                  A{};  // capsule start / box centre
  Vec3                  AB{}; // capsule axis
  double                InvLength2{ 0.0 };
  double                Radius{ 0.0 }; // capsule radius / box rounding
  std::array<double, 9> Axes{};        // box axes as rows
  Vec3                  Half{};        // box half extents less the rounding
  Vec3                  BoundCentre{}; // bounding sphere: |q - BoundCentre| - BoundRadius <= distance
  double                BoundRadius{ 0.0 };
};

struct VertebraModel
{
  int                    Label{ 0 };
  double                 SemiAxisX{ 0 }, SemiAxisY{ 0 }, HalfHeight{ 0 }, Waist{ 0 }, RimRounding{ 0 };
  double                 DiscBelow{ 0 };
  std::vector<Primitive> Posterior;
  Vec3                   LocalLower{}, LocalUpper{};
  Affine                 LocalToCT{}, CTToLocal{};
};

struct CentrelineSample
{
  double X{ 0 }, Y{ 0 }, HalfDepth{ 0 }, HalfWidth{ 0 }, Fraction{ 0 };
};

struct Model
{
  std::vector<VertebraModel>    Vertebrae; // superior first
  std::vector<CentrelineSample> Centreline;
  double                        TableZ0{ 0 };
  double                        Shell{ 1.2 };
  double                        SpineZMin{ 0 }, SpineZMax{ 0 };
  const CentrelineSample &
  CentrelineAt(double z) const;
};

/** Where the model sits on a grid: grid physical point -> CT point (soft
 * tissue) and -> each vertebra's local frame, and each vertebra's index box. */
struct Placement
{
  Affine                           IndexToPhysical{};
  Affine                           Soft{};
  std::vector<Affine>              Vertebra;
  std::vector<std::array<long, 6>> Box; // lower xyz, upper xyz (inclusive)
};

struct Sample
{
  Tissue        Class{ Tissue::Air };
  unsigned char Label{ 0 };
};

Affine
AffineFromTransform(const Transform<double, 3, 3> * t);
Model
BuildModel(int                           firstLabel,
           int                           lastLabel,
           double                        curvatureDegrees,
           double                        shellMM,
           const std::map<int, Affine> & perturbations);
Tissue
EvaluateSoftTissue(const Model & model, const double ctPoint[3]);
double
EvaluateVertebraDistance(const VertebraModel & v, const double localPoint[3]);
Placement
MakePlacement(const Model &               model,
              const Affine &              gridToSoft,
              const std::vector<Affine> & gridToVertebraCT,
              const ImageBase<3> *        grid);
Sample
EvaluateSample(const Model & model, const Placement & pl, const double p[3], const long idx[3]);

} // namespace phantom
} // namespace spinereg
} // namespace itk

#endif
