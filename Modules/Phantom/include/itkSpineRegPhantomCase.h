/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegPhantomCase_h
#define itkSpineRegPhantomCase_h

#include "SpineRegPhantomExport.h"
#include "itkSpineRegTypes.h"

#include <array>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Options of WritePhantomCase(); they mirror
 * `spinereg phantom --out DIR [--seed N] [--levels L1-L5] [--curvature DEG]
 *  [--perturb-mm X --perturb-deg Y]` plus the size preset and the X-ray
 * acquisition. Zero for a detector or grid setting means "the preset's value".
 * \ingroup SpineRegPhantom */
struct PhantomCaseOptions
{
  /** Seed of everything random: CT noise, global pose, perturbations, X-ray noise. */
  unsigned int Seed{ 1 };
  /** "L1-L5", "L2-L4", "L3", ... */
  std::string Levels{ "L1-L5" };
  /** Total lordosis (degrees) spread over the levels. */
  double CurvatureDegrees{ 20.0 };
  /** Per-vertebra perturbation, uniform in +-PerturbMM per axis and
   * +-PerturbDegrees per angle, about each vertebra's centre (0: none). */
  double PerturbMM{ 0.0 };
  double PerturbDegrees{ 0.0 };
  /** Change of curvature between the CT and the intraoperative anatomy
   * (the supine CT, the prone operation): the vertebrae rotate about their
   * intervertebral joints (the midpoint of two neighbouring vertebral
   * centres), the middle vertebra fixed. CurveChangeDegrees of
   * flexion-extension in all (about the left-right axis; positive: the
   * lordosis grows), shared by the joints with +-25 % jitter, plus lateral
   * bending and axial twist uniform in +-CurveChangeJitterDegrees at each
   * joint; on top of the per-vertebra perturbation. 0: none. */
  double CurveChangeDegrees{ 0.0 };
  double CurveChangeJitterDegrees{ 2.0 };
  /** Global pose (world -> CT), uniform in +-GlobalMM / +-GlobalDegrees per
   * component about the spine's centre. */
  double GlobalMM{ 3.0 };
  double GlobalDegrees{ 3.0 };
  /** "full" (0.7 x 0.7 x 1 mm CT) or "small" (2 mm, for tests). */
  std::string Preset{ "full" };
  /** CT noise (HU). */
  double NoiseSigmaHU{ 15.0 };
  /** Detector pixels per axis and pixel spacing (mm); 0 = preset (full: 512 at
   * 0.6 mm; small: 96 at 3.2 mm). */
  unsigned int DetectorSize{ 0 };
  double       DetectorSpacingMM{ 0.0 };
  /** C-arm distances (mm). */
  double SourceToIsocenterDistance{ 750.0 };
  double SourceToDetectorDistance{ 1200.0 };
  /** X-ray acquisition. */
  double TubeVoltageKVp{ 100.0 };
  double PhotonsPerPixel{ 1.0e5 };
  double ScatterToPrimaryRatio{ 0.2 };
  double DetectorBlurSigmaMM{ 0.4 };
  /** Spacing (mm) of the material grid the X-rays are simulated on; 0 =
   * preset (full: 1.2 mm; small: 2.5 mm). */
  double MaterialSpacingMM{ 0.0 };
  /** The CT and label map written are cropped to the vertebrae's bounding box
   * grown by this margin (mm) across the spine (left-right and
   * anterior-posterior; the whole length is kept), while the X-rays image the
   * whole phantom body: as in a clinic, the projections then hold anatomy the
   * CT handed to the registration lacks. 0: the whole CT. */
  double CTCropMarginMM{ 0.0 };
  /** Work units for every threaded step (0: ITK's default). */
  unsigned int NumberOfWorkUnits{ 0 };
  /** Progress: stage name and overall fraction in [0, 1]. */
  std::function<void(const std::string & stage, double fraction)> Progress;
};

/** A change of curvature as rigid motions of the vertebrae about their
 * joints (PhantomCaseOptions::CurveChangeDegrees): for vertebral centres
 * given superior first, joint k (between centres k - 1 and k) turns about
 * the midpoint of the two centres by flexion-extension totalDegrees / (n -
 * 1) x (1 + 0.25 u) about the CT's x axis (left-right), lateral bending
 * jitterDegrees u about y and axial twist jitterDegrees u about z (u uniform
 * in [-1, 1] from `rng`, three draws per joint in that order); each vertebra
 * moves with the joints above it, and the whole is re-centred so that the
 * middle vertebra (index n / 2) stays. Returns one CT-space motion per
 * vertebra (CT point -> moved point); jointAngles, if given, receives each
 * joint's (flexion, bending, twist) in radians. Throws for non-finite angles
 * or a negative jitter. */
SpineRegPhantom_EXPORT std::vector<RigidTransformType::Pointer>
                       MakeCurvatureChange(const std::vector<RigidTransformType::InputPointType> & centres,
                                           double                                                  totalDegrees,
                                           double                                                  jitterDegrees,
                                           std::mt19937 &                                          rng,
                                           std::vector<std::array<double, 3>> *                    jointAngles = nullptr);

/** Writes the synthetic case directory of docs/formats.md into `dir`
 * (created if needed): ct.nii.gz (HU), labels.nii.gz, xray_ap.mha,
 * xray_lat.mha, view_ap.json, view_lat.json and truth.json. Everything is
 * computed in memory first; each file is written atomically, and if one write
 * fails the files already written by this call are removed. The ultrasound
 * files (us.nii.gz, us.json) are left to the ultrasound simulator.
 * Throws an itk::ExceptionObject with a one-line reason on any problem. */
SpineRegPhantom_EXPORT void
WritePhantomCase(const std::string & dir, const PhantomCaseOptions & options);

/** Writes a case of the same layout from a given CT (HU) and its label map
 * (VerSe values, or 1..5 = L1..L5; RelabelTotalSegmentatorVertebrae()
 * converts TotalSegmentator's), so that SpineReg's X-ray simulator images a
 * real patient. The truth is made as in WritePhantomCase() (options.Seed,
 * Levels, GlobalMM / GlobalDegrees, PerturbMM / PerturbDegrees, the curve
 * change), about the centroids of options.Levels' labels. The X-rays image
 * the whole given CT, its HU read as two materials with the phantom's
 * calibration (below 0 HU water of density 1 + HU / 1000; above, water and
 * ICRU-44 cortical bone by volume, 1250 HU being all bone at 1.85 g/cm^3),
 * on a world grid of options.MaterialSpacingMM (preset: full 1.2 mm, small
 * 2.5 mm); a moved vertebra carries its labelled voxels, the place it left is
 * filled with soft tissue (40 HU). The CT written is the given one plus
 * Gaussian noise of options.NoiseSigmaHU, cropped across the spine by
 * options.CTCropMarginMM (so the X-rays hold anatomy the written CT lacks),
 * with its label map likewise. options.CurvatureDegrees is not used. Throws
 * an itk::ExceptionObject for a CT holding NaN, a label map that does not
 * match it, levels absent from it, and every bad option of WritePhantomCase();
 * no partial case is left. */
SpineRegPhantom_EXPORT void
WriteCTCase(const std::string &        dir,
            const CTImageType *        ct,
            const LabelImageType *     labels,
            const PhantomCaseOptions & options);

} // namespace spinereg
} // namespace itk

#endif
