/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundAcquisitionSimulator_h
#define itkUltrasoundAcquisitionSimulator_h

#include "SpineRegPhantomExport.h"
#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegPhantomCase.h"

#include <string>

namespace itk
{
/** \class UltrasoundAcquisitionSimulator
 * \brief A 3D freehand-like ultrasound sweep of the phantom's intraoperative
 * anatomy, made with a model deliberately different from the LC2 simulation.
 *
 * The anatomy is the phantom's analytic tissue map at the true poses
 * (SpinePhantomGenerator::GenerateTissueMap), never the CT voxels. Per voxel
 * of the ultrasound grid:
 * - scatterers: a voxel holds a scatterer with a tissue-dependent probability
 *   (density) and a complex Gaussian amplitude scaled by the tissue's
 *   echogenicity (fat hypoechoic, muscle and skin brighter, CSF nearly
 *   anechoic); tissue boundaries along the beam add specular echoes;
 * - bone: the first bone voxel of each scan line is a strong specular
 *   reflector whose amplitude falls with the angle between the surface normal
 *   (from the neighbouring lines' hit depths) and the beam, so only surfaces
 *   facing the probe are bright; a weaker reverberation follows it;
 * - shadows: behind the first bone hit only a faint residual remains;
 * - attenuation: round-trip exp(-2 alpha f depth) (AttenuationDBPerCmMHz at
 *   FrequencyMHz), compensated by a time-gain curve that is deliberately
 *   imperfect (TGCCompensation < 1 of the true slope, plus a ripple);
 * - point spread function: the complex scatterer field is convolved with an
 *   anisotropic PSF (axial Gaussian with a carrier, lateral and elevational
 *   Gaussians, AxialPSFSigmaMM < LateralPSFSigmaMM < ElevationPSFSigmaMM);
 *   the envelope (modulus) shows fully developed speckle;
 * - electronic noise, then log compression of DynamicRangeDB to 8 bits
 *   (1..255 inside the field of view; 0 marks voxels outside it, which
 *   includes the air above the skin: the probe couples through gel).
 *
 * Geometry: the grid's third axis is the beam (posterior to anterior through
 * the skin of the back), the first lateral (patient left), the second the
 * sweep (superior), all tilted by BeamTiltDegrees about the sweep axis. The
 * field of view covers the posterior elements of three consecutive vertebrae
 * (CenterLevel and its neighbours; by default the middle of the phantom's
 * levels): laterally LateralWidthMM wide, along the sweep their bone's extent
 * plus a margin, in depth from just outside the skin to DepthMM. Along the
 * sweep the probe's lateral position wobbles as in a freehand sweep (the
 * field of view's lateral edges shift slowly with the sweep position).
 *
 * Random numbers: std::mt19937 seeded per scan line from Seed, so the output
 * depends only on the parameters, never on the number of threads.
 * \ingroup SpineRegPhantom */
class SpineRegPhantom_EXPORT UltrasoundAcquisitionSimulator : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(UltrasoundAcquisitionSimulator);

  using Self = UltrasoundAcquisitionSimulator;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(UltrasoundAcquisitionSimulator, Object);

  using OutputImageType = Image<unsigned char, 3>;
  using VectorType = Vector<double, 3>;

  /** Full: 0.8 mm spacing; Small: 1.6 mm (tests). SetSpacingMM afterwards overrides. */
  enum class SizePreset
  {
    Full,
    Small
  };
  void
  SetPreset(SizePreset preset);

  /** The phantom (levels, curvature, shapes); required. */
  itkSetConstObjectMacro(Generator, SpinePhantomGenerator);
  itkGetConstObjectMacro(Generator, SpinePhantomGenerator);
  /** Ground truth of the case (world -> CT, global and per vertebra); required. */
  void
  SetTruth(const spinereg::CaseTruth & truth)
  {
    m_Truth = truth;
    this->Modified();
  }

  /** Isotropic voxel spacing of the ultrasound volume (mm, 0.2..4). */
  itkSetMacro(SpacingMM, double);
  itkGetConstMacro(SpacingMM, double);
  /** Middle vertebra of the three scanned (VerSe label); 0 = the middle level. */
  itkSetMacro(CenterLevel, int);
  itkGetConstMacro(CenterLevel, int);
  /** Lateral width (mm) and depth from the skin (mm) of the field of view. */
  itkSetMacro(LateralWidthMM, double);
  itkGetConstMacro(LateralWidthMM, double);
  itkSetMacro(DepthMM, double);
  itkGetConstMacro(DepthMM, double);
  /** Tilt of the beam about the sweep axis (degrees). */
  itkSetMacro(BeamTiltDegrees, double);
  itkGetConstMacro(BeamTiltDegrees, double);
  /** Centre frequency (MHz) and tissue attenuation (dB/cm/MHz). */
  itkSetMacro(FrequencyMHz, double);
  itkGetConstMacro(FrequencyMHz, double);
  itkSetMacro(AttenuationDBPerCmMHz, double);
  itkGetConstMacro(AttenuationDBPerCmMHz, double);
  /** Fraction of the attenuation slope the time-gain compensation undoes. */
  itkSetMacro(TGCCompensation, double);
  itkGetConstMacro(TGCCompensation, double);
  /** PSF standard deviations (mm). */
  itkSetMacro(AxialPSFSigmaMM, double);
  itkGetConstMacro(AxialPSFSigmaMM, double);
  itkSetMacro(LateralPSFSigmaMM, double);
  itkGetConstMacro(LateralPSFSigmaMM, double);
  itkSetMacro(ElevationPSFSigmaMM, double);
  itkGetConstMacro(ElevationPSFSigmaMM, double);
  /** Displayed dynamic range (dB) of the log compression. */
  itkSetMacro(DynamicRangeDB, double);
  itkGetConstMacro(DynamicRangeDB, double);
  /** Amplitude of the lateral freehand wobble (mm). */
  itkSetMacro(SweepWobbleMM, double);
  itkGetConstMacro(SweepWobbleMM, double);
  /** Seed of the speckle, noise and wobble. */
  itkSetMacro(Seed, unsigned int);
  itkGetConstMacro(Seed, unsigned int);
  /** Work units (0 = ITK's default). */
  itkSetMacro(NumberOfWorkUnits, unsigned int);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);

  /** Simulates; throws on bad parameters. */
  void
  Update();

  /** The 8-bit volume (0 outside the field of view). */
  OutputImageType *
  GetOutput() const
  {
    return m_Output;
  }
  /** Beam direction in world space (unit; the grid's third axis). */
  const VectorType &
  GetBeamDirection() const
  {
    return m_BeamDirection;
  }
  /** The tissue map on the ultrasound grid used for the last Update (for tests). */
  SpinePhantomGenerator::TissueImageType *
  GetTissueMap() const
  {
    return m_TissueMap;
  }

protected:
  UltrasoundAcquisitionSimulator() = default;
  ~UltrasoundAcquisitionSimulator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  SpinePhantomGenerator::ConstPointer m_Generator;
  spinereg::CaseTruth                 m_Truth;
  double                              m_SpacingMM{ 0.8 };
  int                                 m_CenterLevel{ 0 };
  double                              m_LateralWidthMM{ 80.0 };
  double                              m_DepthMM{ 70.0 };
  double                              m_BeamTiltDegrees{ 4.0 };
  double                              m_FrequencyMHz{ 5.0 };
  double                              m_AttenuationDBPerCmMHz{ 0.5 };
  double                              m_TGCCompensation{ 0.8 };
  double                              m_AxialPSFSigmaMM{ 0.35 };
  double                              m_LateralPSFSigmaMM{ 0.8 };
  double                              m_ElevationPSFSigmaMM{ 1.3 };
  double                              m_DynamicRangeDB{ 50.0 };
  double                              m_SweepWobbleMM{ 5.0 };
  unsigned int                        m_Seed{ 1 };
  unsigned int                        m_NumberOfWorkUnits{ 0 };

  OutputImageType::Pointer                        m_Output;
  SpinePhantomGenerator::TissueImageType::Pointer m_TissueMap;
  VectorType                                      m_BeamDirection;
};

namespace spinereg
{
/** Options of WriteUltrasoundCase(). Zero = the preset's value.
 * \ingroup SpineRegPhantom */
struct UltrasoundCaseOptions
{
  /** "" = follow the case's preset ("full" -> 0.8 mm, "small" -> 1.6 mm). */
  std::string Preset;
  double      SpacingMM{ 0.0 };
  /** Seed of the speckle (0 = the case's seed). */
  unsigned int Seed{ 0 };
  unsigned int NumberOfWorkUnits{ 0 };
};

/** Adds DIR/us.nii.gz (8-bit, 0 outside the field of view) and DIR/us.json
 * ({"beam_direction": [x, y, z], ...}) to a case written by
 * WritePhantomCase(dir, caseOptions): the phantom is rebuilt from the same
 * options and the truth is read from DIR/truth.json. Files are written
 * atomically; throws an ExceptionObject with a one-line reason. */
SpineRegPhantom_EXPORT void
WriteUltrasoundCase(const std::string &           dir,
                    const PhantomCaseOptions &    caseOptions,
                    const UltrasoundCaseOptions & options = UltrasoundCaseOptions());

/** The same with a generator and truth at hand (no reading). */
SpineRegPhantom_EXPORT void
WriteUltrasoundCase(const std::string &           dir,
                    const SpinePhantomGenerator * generator,
                    const CaseTruth &             truth,
                    bool                          smallPreset,
                    const UltrasoundCaseOptions & options = UltrasoundCaseOptions());
} // namespace spinereg
} // namespace itk

#endif
