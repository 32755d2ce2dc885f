/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkPatchLC2_h
#define itkPatchLC2_h

#include "SpineRegUltrasoundExport.h"
#include "itkLC2Moments.h"
#include "itkMultiThreaderBase.h"

#include <array>
#include <vector>

namespace itk
{
namespace spinereg
{
/** \brief Patch-wise LC2 (Wein 2008) from one simulation's per-voxel buffers.
 *
 * Fills the 16 LC2Moments channels per voxel from the simulation's labels
 * (UltrasoundVoxelClass), the mapped CT p, the reflection R and the
 * ultrasound U (p and U shifted by pShift, uShift so that the float sums stay
 * well conditioned), box-filters each channel over (2 radius + 1)^3 windows,
 * fits LC2 (ComputeLC2FromMoments) in every patch centred on a voxel of the
 * stride grid that has at least half its window inside the field of view, and
 * returns the mean patch LC2 weighted by each patch's ultrasound standard
 * deviation (0 when no patch is valid). The reduction runs in a fixed order:
 * the same value for any number of threads. Used by LC2Metric and
 * GroupwiseLC2Metric.
 * \param u, p, r, label the evaluation-grid buffers (size[0] size[1] size[2] voxels, x fastest)
 * \param size the evaluation grid size
 * \param pShift, uShift subtracted from p and u before accumulation
 * \param radius patch half-width in voxels
 * \param stride patch-centre spacing in voxels (0: max(1, radius))
 * \param uBone the (shifted) ultrasound value of bone-interface voxels
 * \param threader runs the box filter and the patch fits
 * \param channels work buffer (16 floats per voxel), reused between calls
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT double
ComputePatchLC2(const float *         u,
                const float *         p,
                const float *         r,
                const unsigned char * label,
                const long            size[3],
                float                 pShift,
                float                 uShift,
                long                  radius,
                long                  stride,
                double                uBone,
                MultiThreaderBase *   threader,
                std::vector<float> &  channels);

/** \brief Patch-wise LC2 of the CT's intensity and gradient magnitude (Wein
 * et al. 2008 and 2013, Fuerst et al. 2014), without an ultrasound simulation.
 *
 * In every patch of (2 radius + 1)^3 evaluation voxels, the ultrasound U is
 * fitted by least squares as alpha HU + beta |grad HU| + gamma over the
 * patch's field-of-view voxels; the patch's LC2 is the fraction of its
 * variance of U that the fit explains, and the measure is the mean patch LC2
 * weighted by each patch's standard deviation of U. The fit is local, so a
 * gain that varies with depth or across the sweep, angle-dependent bone
 * echoes and partial shadows cost nothing that a patch's own alpha, beta,
 * gamma absorb; dark patches (shadows, anechoic tissue) weigh little.
 *
 * The patches, their voxels and their weights depend on the ultrasound alone:
 * patch centres lie on a lattice of `stride` voxels, and a patch takes part
 * if at least half its window lies in the field of view and its U is not
 * constant. The set is fixed when Prepare() runs, so every pose is scored on
 * the same voxels (where the CT does not reach, its edge-clamped values
 * stand in, which explain nothing). Evaluate() builds the window sums with
 * separable running sums decimated to the lattice (cost linear in the grid,
 * independent of the patch size) and reduces in a fixed order: the same
 * value for any number of threads.
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT IntensityGradientPatchLC2
{
public:
  /** Fixes the grid, the patches and their U statistics.
   * \param size grid size (x fastest, as ITK buffers)
   * \param gradientMatrix row-major index-to-physical gradient matrix (M^-T)
   * \param u the ultrasound on the grid
   * \param mask 1 = field of view (same size)
   * \param radius patch half-width in voxels (>= 1)
   * \param stride lattice spacing in voxels (0 = radius)
   * Throws an ExceptionObject when no patch qualifies. */
  void
  Prepare(const long                         size[3],
          const double                       gradientMatrix[9],
          const std::vector<float> &         u,
          const std::vector<unsigned char> & mask,
          long                               radius,
          long                               stride);

  /** Keeps only the patches whose centre voxel is flagged (e.g. the
   * neighbourhood of the bone that a groupwise registration moves, where the
   * rest of the field of view only dilutes the measure); after Prepare().
   * Returns the number of patches left; throws when none is.
   * \param centres one flag per grid voxel */
  size_t
  RestrictPatches(const std::vector<unsigned char> & centres);

  /** The measure for the CT sampled on the grid (HU, valid on the field of
   * view dilated by one voxel). Not thread-safe (scratch buffers).
   * \param hu the sampled CT
   * \param threader splits the running sums over lines */
  double
  Evaluate(const float * hu, MultiThreaderBase * threader) const;

  /** Evaluate(), keeping what it made as the base of EvaluateChange(). */
  double
  EvaluateAndKeep(const float * hu, MultiThreaderBase * threader) const;

  /** Evaluate() of a CT that differs from the base's (the last
   * EvaluateAndKeep()) only inside a box of voxels, bit for bit: only the
   * gradient features, x rows and y lines that the box reaches are made
   * again (the groupwise search that moves one vertebra at a time,
   * where the box is that vertebra's), the rest is the base's, and the base
   * stays as it was. Throws without a base (or after Prepare(),
   * RestrictPatches() or SetGradientFeatures(), which drop it).
   * \param hu the sampled CT
   * \param changed the box {lo0, lo1, lo2, hi0, hi1, hi2} (voxel indices,
   * half-open, clipped to the grid) outside which hu is the base's
   * \param threader splits the running sums over lines */
  double
  EvaluateChange(const float * hu, const long changed[6], MultiThreaderBase * threader) const;

  /** Number of patches that take part. */
  size_t
  GetNumberOfPatches() const
  {
    return m_Patches.size();
  }

private:
  struct Patch
  {
    size_t Cell; // index into the decimated lattice
    double N, SU, SUU, Weight;
  };

public:
  /** What accompanies HU in each patch's fit. */
  enum class GradientFeatures
  {
    /** |grad HU| (Wein 2008). */
    Magnitude,
    /** max(0, d . grad HU): the gradient along the beam d, only where HU
     * rises along it (surfaces that face the probe). */
    Beam,
    /** Both. */
    MagnitudeAndBeam
  };
  /** The features and the beam direction (physical, unit); after Prepare(),
   * before Evaluate().
   * \param echoDepth with a positive depth (mm), each patch's fit gets one
   * more feature, the bone echo: at every voxel, the sum of max(0, d . grad HU)
   * over the voxels above it (towards the probe) up to echoDepth, one grid
   * step along the beam apart. A bone echo is as thick as the scanner's pulse
   * and its reverberation make it; with |grad HU| alone the fit lines the CT's
   * surface up with the middle of the echo, deeper than the bone, and with
   * this feature it can explain the whole echo from the surface down.
   * 0: no echo feature. Throws for a negative or non-finite depth, or before
   * Prepare(). */
  void
  SetGradientFeatures(GradientFeatures features, const double beam[3], double echoDepth = 0.0);

  /** The echo feature's steps: one index offset per voxel step along the beam (empty: no echo feature). */
  const std::vector<std::array<long, 3>> &
  GetEchoOffsets() const
  {
    return m_EchoOffsets;
  }

private:
  GradientFeatures           m_Features{ GradientFeatures::Magnitude };
  double                     m_Beam[3]{ 0, 0, 1 };
  long                       m_Size[3]{ 0, 0, 0 };
  long                       m_Lattice[3]{ 0, 0, 0 };
  long                       m_Radius{ 1 };
  long                       m_Stride{ 1 };
  double                     m_Gradient[9]{};
  std::vector<float>         m_U;
  std::vector<unsigned char> m_Mask;
  std::vector<int>           m_RowLo, m_RowHi; // per x row: the span of its field-of-view voxels
  // Per x row: the span of the field-of-view voxels that some patch's window
  // holds (Evaluate's features are made there only), and where the echo
  // feature reads the beam-facing gradient.
  std::vector<int>                 m_UseLo, m_UseHi, m_AlongLo, m_AlongHi;
  std::vector<Patch>               m_Patches;
  double                           m_WeightSum{ 0.0 };
  std::vector<std::array<long, 3>> m_EchoOffsets; // empty: no echo feature
  mutable std::vector<double>      m_SumX, m_SumY, m_SumZ;
  // With the echo feature: per voxel |grad HU| and the beam-facing gradient, interleaved.
  mutable std::vector<float> m_GradientFeatures;
  /** The buffers of EvaluateAndKeep(); a copy of the object starts without. */
  struct ChangeBase
  {
    ChangeBase() = default;
    ChangeBase(const ChangeBase &) {}
    ChangeBase &
    operator=(const ChangeBase &)
    {
      return *this = ChangeBase();
    }
    ChangeBase(ChangeBase &&) = default;
    ChangeBase &
                        operator=(ChangeBase &&) = default;
    bool                Valid{ false };
    bool                WorkingIsBase{ false }; // the working buffers hold the base
    double              Value{ 0.0 };
    std::vector<double> SumX, SumY;
    std::vector<float>  Features;
  };
  mutable ChangeBase m_Base;

  /** Evaluate() of everything (changed null) or, from the base, of what a change inside `changed` reaches. */
  double
  Run(const float * hu, const long * changed, MultiThreaderBase * threader) const;
  /** Puts the base's values back where Run() with a box made its own. */
  void
  RestoreBase(const long rLo[3], const long rHi[3], const long fLo[3], const long fHi[3], unsigned C) const;

  /** The centre voxel of a lattice cell: its lattice index times the stride, per axis. */
  void
  LatticeCentre(size_t cell, long centre[3]) const;
  /** Sets the spans above from the patches and the echo offsets. */
  void
  UpdateSpans();
};

} // namespace spinereg
} // namespace itk

#endif
