/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianPriorFit_h
#define itkRadiativeGaussianPriorFit_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegTypes.h"

#include <string>

namespace itk
{
namespace spinereg
{
using DensityImageType = Image<float, 3>;

/** The attenuation of one vertebra: mu = muWater (HU - backgroundHU) / 1000, clamped
 * at 0, inside the label (backgroundHU = -1000, the default, gives the usual
 * mu = muWater (1 + HU / 1000); 0 gives the excess over water, what an X-ray
 * shows of a bone inside soft tissue), 0 outside, on the CT's grid cropped to the label's
 * bounding box plus marginMM (origin, spacing and direction kept).
 * Throws on a NaN in the CT, a label map that does not match the CT, or an
 * empty label.
 * \param ct CT in HU.
 * \param labels label map on the CT grid.
 * \param label the vertebra's label value (VerSe: L1 = 20 .. L5 = 24).
 * \param muWater attenuation of water (1/mm), 0.02 by default.
 * \param marginMM margin around the label's box (mm). */
SpineRegRadiativeGaussians_EXPORT DensityImageType::Pointer
                                  ComputeVertebraAttenuation(const CTImageType *    ct,
                                                             const LabelImageType * labels,
                                                             int                    label,
                                                             double                 muWater = 0.02,
                                                             double                 marginMM = 4.0,
                                                             double                 backgroundHU = -1000.0);

/** Block-averages an image by an integer factor per axis (the new voxel centre
 * is the mean of its block's centres; direction kept; a partial last block is dropped). */
SpineRegRadiativeGaussians_EXPORT DensityImageType::Pointer
                                  ShrinkByAveraging(const DensityImageType * image, unsigned int factor);

/** PSNR (dB) of an image against a reference on the same grid; range =
 * the reference's maximum minus minimum. */
SpineRegRadiativeGaussians_EXPORT double
ComputeImagePSNR(const DensityImageType * image, const DensityImageType * reference);

/** Mean SSIM (7^3 box windows, range as in ComputeImagePSNR) on the same grid. */
SpineRegRadiativeGaussians_EXPORT double
ComputeImageSSIM(const DensityImageType * image, const DensityImageType * reference);

/** Options of FitRadiativeGaussianPrior(). */
struct RadiativeGaussianPriorOptions
{
  /** Attenuation of water (1/mm). */
  double MuWater{ 0.02 };
  /** HU value of zero attenuation (see ComputeVertebraAttenuation). */
  double BackgroundHU{ -1000.0 };
  /** Spacing of the initial lattice of Gaussians over the label (mm). */
  double LatticeSpacing{ 3.0 };
  /** Fit on the attenuation block-averaged by this factor (1 = CT grid). */
  unsigned int ShrinkFactor{ 2 };
  /** Adam iterations. */
  unsigned int Iterations{ 120 };
  /** Adam learning rates per parameter kind: density (1/mm), centre (mm),
   * quaternion, log-scale. */
  double LearningRateDensity{ 0.002 };
  double LearningRateCenter{ 0.15 };
  double LearningRateQuaternion{ 0.02 };
  double LearningRateLogScale{ 0.03 };
  /** Margin of the crop around the label (mm). */
  double MarginMM{ 4.0 };
  /** Voxelizer cut-off (sigma). */
  double CutoffSigma{ 3.0 };
};

/** What FitRadiativeGaussianPrior() returns. */
struct RadiativeGaussianPriorResult
{
  /** The fitted set, in CT physical coordinates. */
  RadiativeGaussianSet Gaussians;
  /** The vertebra's attenuation (full CT resolution, cropped): the truth the fit is scored on. */
  DensityImageType::Pointer Target;
  /** The fitted set voxelized on Target's grid. */
  DensityImageType::Pointer Fitted;
  double                    PSNR{ 0.0 };
  double                    SSIM{ 0.0 };
  double                    InitialLoss{ 0.0 };
  double                    FinalLoss{ 0.0 };
  unsigned int              Iterations{ 0 };
  double                    Seconds{ 0.0 };
};

/** Fits a Gaussian set to a CT vertebra (the patient-specific prior).
 * Initialisation: one isotropic Gaussian per lattice point inside the label
 * (sigma = 0.6 lattice spacing, density the local attenuation divided by the
 * lattice overlap factor). Optimisation: Adam on the mean squared error
 * between the voxelized set and the attenuation (on the shrunk grid), with the
 * voxelizer's analytic adjoint. Densities are kept >= 0 and scales within the
 * set's valid range. Deterministic. Throws on an empty label. */
SpineRegRadiativeGaussians_EXPORT RadiativeGaussianPriorResult
FitRadiativeGaussianPrior(const CTImageType *                   ct,
                          const LabelImageType *                labels,
                          int                                   label,
                          const RadiativeGaussianPriorOptions & options = RadiativeGaussianPriorOptions());

/** The same on an attenuation image already prepared (e.g. by ComputeVertebraAttenuation). */
SpineRegRadiativeGaussians_EXPORT RadiativeGaussianPriorResult
FitRadiativeGaussianPriorToDensity(const DensityImageType *              target,
                                   const RadiativeGaussianPriorOptions & options = RadiativeGaussianPriorOptions());

/** Adam state for a flat parameter vector of a Gaussian set, with one
 * learning rate per parameter kind (density, centre, quaternion, log-scale)
 * and the projections that keep the set valid (density >= 0, scales in range). */
class SpineRegRadiativeGaussians_EXPORT RadiativeGaussianAdam
{
public:
  /** \param n number of parameters (11 per Gaussian).
   * \param lrDensity, lrCenter, lrQuaternion, lrLogScale step sizes per kind. */
  RadiativeGaussianAdam(size_t n, double lrDensity, double lrCenter, double lrQuaternion, double lrLogScale);
  /** One Adam step on `parameters` with `gradient`; lrScale multiplies every rate. */
  void
  Step(std::vector<double> & parameters, const std::vector<double> & gradient, double lrScale = 1.0);

private:
  std::vector<double> m_M, m_V;
  double              m_Rates[4];
  unsigned int        m_T{ 0 };
};

} // namespace spinereg
} // namespace itk

#endif
