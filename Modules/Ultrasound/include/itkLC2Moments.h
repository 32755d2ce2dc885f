/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkLC2Moments_h
#define itkLC2Moments_h

#include "SpineRegUltrasoundExport.h"

#include <algorithm>

namespace itk
{
namespace spinereg
{
/** \brief Sufficient statistics of one LC2 evaluation (Gill 2009, eq. 3.7-3.8).
 *
 * The simulation is f = alpha p + beta R + gamma on the "fit" voxels (not
 * occluded, not bone interface), f = psi (the mean ultrasound intensity over
 * them) on the occluded voxels and f = Umax on the bone-interface voxels.
 * Because every term of sum (U - f)^2 is a polynomial in these sums, one pass
 * over the voxels accumulating the moments below is all an evaluation needs;
 * the same structure, box-filtered, gives the patch-wise LC2.
 *
 * Pure numerics: no ITK dependence beyond the export macro.
 * \ingroup SpineRegUltrasound */
struct SpineRegUltrasound_EXPORT LC2Moments
{
  // Fit set (normal voxels): p = mapped CT, R = log-compressed reflection, U = ultrasound.
  double N{ 0 };
  double Sp{ 0 };
  double SR{ 0 };
  double Spp{ 0 };
  double SpR{ 0 };
  double SRR{ 0 };
  double SU{ 0 };
  double SUp{ 0 };
  double SUR{ 0 };
  double SUU{ 0 };
  // Occluded set.
  double OccN{ 0 };
  double OccSU{ 0 };
  double OccSUU{ 0 };
  // Bone-interface set.
  double BoneN{ 0 };
  double BoneSU{ 0 };
  double BoneSUU{ 0 };
  // Field-of-view voxels that the CT does not cover at this pose (see
  // SetFieldOfViewTotals): f = their mean U, like the occluded set.
  double OutsideN{ 0 };
  double OutsideSU{ 0 };
  double OutsideSUU{ 0 };

  /** Adds one fit voxel. */
  void
  AddFit(double p, double r, double u)
  {
    N += 1.0;
    Sp += p;
    SR += r;
    Spp += p * p;
    SpR += p * r;
    SRR += r * r;
    SU += u;
    SUp += u * p;
    SUR += u * r;
    SUU += u * u;
  }
  void
  AddOccluded(double u)
  {
    OccN += 1.0;
    OccSU += u;
    OccSUU += u * u;
  }
  void
  AddBone(double u)
  {
    BoneN += 1.0;
    BoneSU += u;
    BoneSUU += u * u;
  }
  LC2Moments &
  operator+=(const LC2Moments & o);

  /** Number of overlapping voxels of all three classes. */
  double
  GetTotalCount() const
  {
    return N + OccN + BoneN;
  }
  /** Scores the whole field of view, not only the voxels the CT covers:
   * given the count and the sums of U and U^2 over every field-of-view voxel
   * (fixed for a registration), the voxels not accumulated above become the
   * Outside set. Without it LC2 would be a fit over a pose-dependent subset,
   * and a pose that moves the field of view partly off the CT would drop the
   * voxels it explains worst: on a CT cropped around the spine, rigid LC2
   * walked from the true pose (98 % of the field of view on the CT) to one
   * with 77 % on it and a higher LC2. */
  void
  SetFieldOfViewTotals(double n, double sumU, double sumUU)
  {
    OutsideN = std::max(0.0, n - GetTotalCount());
    OutsideSU = OutsideN > 0.0 ? sumU - (SU + OccSU + BoneSU) : 0.0;
    OutsideSUU = OutsideN > 0.0 ? std::max(0.0, sumUU - (SUU + OccSUU + BoneSUU)) : 0.0;
  }
};

/** What one LC2 evaluation found. */
struct SpineRegUltrasound_EXPORT LC2Result
{
  /** 1 - sum (U - f)^2 / (N Var U); 0 when undefined (no voxels, Var U = 0). */
  double LC2{ 0.0 };
  double Alpha{ 0.0 };
  double Beta{ 0.0 };
  double Gamma{ 0.0 };
  double Psi{ 0.0 };
  /** Sum of squared residuals and the number N of overlapping voxels. */
  double SumSquaredResiduals{ 0.0 };
  double NumberOfVoxels{ 0.0 };
  double VarianceU{ 0.0 };
  /** Rank of the (column-scaled) 3x3 normal matrix actually used (3 when
   * well posed; less when p, R and 1 are collinear on the fit voxels, in
   * which case the minimum-norm least-squares solution is used). */
  int  Rank{ 0 };
  bool Valid{ false };
};

/** Least-squares fit of alpha, beta, gamma on the fit voxels (a 3x3 normal
 * system, Jacobi-scaled, solved with an eigen-decomposition pseudo-inverse so
 * that singular systems give the minimum-norm solution instead of NaN), psi =
 * mean U over the occluded voxels, bone voxels = uMax, then LC2. Returns
 * Valid = false (LC2 = 0) when there are no voxels or Var U <= minimumVariance.
 * \param m the accumulated moments
 * \param uMax the ultrasound intensity assigned to bone-interface voxels
 * \param minimumVariance below this Var U, LC2 is undefined */
SpineRegUltrasound_EXPORT LC2Result
ComputeLC2FromMoments(const LC2Moments & m, double uMax, double minimumVariance = 1e-12);

} // namespace spinereg
} // namespace itk

#endif
