/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkXRayAcquisitionSimulator_h
#define itkXRayAcquisitionSimulator_h

#include "SpineRegPhantomExport.h"
#include "itkImage.h"
#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkXRayViewGeometry.h"

#include <vector>

namespace itk
{
/** \class XRayAcquisitionSimulator
 * \brief Simulates an X-ray acquisition of material volumes; deliberately NOT
 * the DRR model of the registration methods.
 *
 * Inputs are two density volumes on one grid (SpinePhantomGenerator's
 * GenerateMaterialVolumes()): water-equivalent soft tissue and ICRU-44
 * cortical bone, in g/cm^3. For each detector pixel, Supersampling x
 * Supersampling rays from the source through the pixel's area march the grid
 * (trilinear, step StepFraction x the smallest voxel spacing, honouring the
 * grid's origin, spacing and direction) and integrate both densities. Per
 * energy bin E the transmission is
 * `T_E = exp(-(mu_w(E) A_soft + mu_b(E) A_bone))` with tabulated mass
 * attenuation coefficients (NIST XCOM / Hubbell & Seltzer, NISTIR 5632:
 * "Water, Liquid" and "Bone, Cortical (ICRU-44)"), averaged over the pixel's
 * rays. The spectrum is a tungsten-like Kramers spectrum
 * `N(E) ~ (kVp - E) / E` in 10 keV bins from 20 keV to the tube voltage,
 * hardened by AluminiumFiltrationMM of aluminium (or any spectrum given with
 * SetSpectrum()). The detector integrates energy.
 *
 * Scatter: a low-frequency fraction of the primary,
 * `S = SPR * G_s(I_p) * G_s(1 - I_p / I0)` with G_s a Gaussian of
 * ScatterSigmaMM on the detector: in a broad, thick body the scatter-to-primary
 * ratio tends to ScatterToPrimaryRatio, with no object there is none.
 * Quantum noise: the expected photon count in bin E is
 * `PhotonsPerPixel w_E T_E (1 + S / I_p)` (PhotonsPerPixel is the unattenuated
 * count per pixel); counts are drawn from Poisson distributions (std::mt19937
 * seeded per detector row from Seed, so independent of the number of
 * threads), then the energy signal is blurred by a Gaussian point-spread
 * function (DetectorBlurSigmaMM) and log-converted against the flat field:
 * the output holds `-log(I / I0)`, the "line-integral" intensity of view.json.
 *
 * A view whose rays all miss the volume (or whose volume is empty along every
 * ray) throws a clear exception unless ThrowIfViewMissesVolume is off; then the
 * image is ~0 and GetFractionOfRaysHittingVolume() reports 0.
 *
 * \ingroup SpineRegPhantom
 */
class SpineRegPhantom_EXPORT XRayAcquisitionSimulator : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(XRayAcquisitionSimulator);

  using Self = XRayAcquisitionSimulator;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(XRayAcquisitionSimulator, Object);

  using MaterialImageType = Image<float, 3>;
  using OutputImageType = Image<float, 2>;

  /** Water-equivalent soft-tissue density (g/cm^3). Required. */
  void
  SetSoftTissueDensity(const MaterialImageType * image);
  /** ICRU-44 cortical-bone density (g/cm^3) on the same grid; may be null (no bone). */
  void
  SetBoneDensity(const MaterialImageType * image);

  /** The view: source, detector placement, size and spacing. */
  void
  SetGeometry(const XRayViewGeometry & geometry);
  const XRayViewGeometry &
  GetGeometry() const
  {
    return m_Geometry;
  }

  /** Tube voltage (kVp) of the built-in spectrum, 40..150. */
  itkSetMacro(TubeVoltageKVp, double);
  itkGetConstMacro(TubeVoltageKVp, double);
  /** Inherent plus added aluminium filtration of the built-in spectrum (mm). */
  itkSetMacro(AluminiumFiltrationMM, double);
  itkGetConstMacro(AluminiumFiltrationMM, double);
  /** An explicit spectrum: energies (keV, within 20..150) and relative photon
   * numbers (> 0); replaces the built-in one. An empty call restores it. */
  void
  SetSpectrum(const std::vector<double> & energiesKeV, const std::vector<double> & photonWeights);
  /** The spectrum in use (normalised photon weights). */
  void
  GetSpectrum(std::vector<double> & energiesKeV, std::vector<double> & photonWeights) const;

  /** Unattenuated photons per detector pixel (all bins); 0 = noiseless. */
  itkSetMacro(PhotonsPerPixel, double);
  itkGetConstMacro(PhotonsPerPixel, double);
  /** Scatter-to-primary ratio behind a broad thick object; 0 = no scatter. */
  itkSetMacro(ScatterToPrimaryRatio, double);
  itkGetConstMacro(ScatterToPrimaryRatio, double);
  /** Width (mm on the detector) of the scatter kernel. */
  itkSetMacro(ScatterSigmaMM, double);
  itkGetConstMacro(ScatterSigmaMM, double);
  /** Detector point-spread function (Gaussian sigma, mm); 0 = none. */
  itkSetMacro(DetectorBlurSigmaMM, double);
  itkGetConstMacro(DetectorBlurSigmaMM, double);
  /** Rays per pixel along each detector axis (1..4). */
  itkSetMacro(Supersampling, unsigned int);
  itkGetConstMacro(Supersampling, unsigned int);
  /** March step as a fraction of the smallest voxel spacing (0.05..2). */
  itkSetMacro(StepFraction, double);
  itkGetConstMacro(StepFraction, double);
  /** Seed of the quantum noise. */
  itkSetMacro(Seed, unsigned int);
  itkGetConstMacro(Seed, unsigned int);
  /** Work units; 0 uses ITK's default. */
  itkSetMacro(NumberOfWorkUnits, unsigned int);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);
  /** Throw when no ray sees anything (default on). */
  itkSetMacro(ThrowIfViewMissesVolume, bool);
  itkGetConstMacro(ThrowIfViewMissesVolume, bool);
  itkBooleanMacro(ThrowIfViewMissesVolume);

  /** Runs the simulation. Throws on bad input (missing or mismatched volumes,
   * NaN, invalid geometry or parameters) and, by default, on a missed view. */
  void
  Update();

  /** -log(I / I0) image (view's size and spacing, origin 0, identity direction). */
  OutputImageType *
  GetOutput() const;
  /** The noiseless, scatter-free, unblurred polychromatic -log(T) image. */
  OutputImageType *
  GetPrimaryLineIntegral() const;
  /** Fraction of the rays that crossed a non-empty part of the volume. */
  itkGetConstMacro(FractionOfRaysHittingVolume, double);

  /** Mass attenuation coefficients (cm^2/g), log-log interpolated in the NIST
   * tables, for 20 <= E <= 150 keV. */
  static double
  WaterMassAttenuation(double energyKeV);
  static double
  CorticalBoneMassAttenuation(double energyKeV);
  static double
  AluminiumMassAttenuation(double energyKeV);

protected:
  XRayAcquisitionSimulator() = default;
  ~XRayAcquisitionSimulator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  BuildSpectrum(std::vector<double> & energies, std::vector<double> & weights) const;

  MaterialImageType::ConstPointer m_SoftTissue;
  MaterialImageType::ConstPointer m_Bone;
  XRayViewGeometry                m_Geometry;
  double                          m_TubeVoltageKVp{ 100.0 };
  double                          m_AluminiumFiltrationMM{ 2.5 };
  std::vector<double>             m_CustomEnergies;
  std::vector<double>             m_CustomWeights;
  double                          m_PhotonsPerPixel{ 1.0e5 };
  double                          m_ScatterToPrimaryRatio{ 0.2 };
  double                          m_ScatterSigmaMM{ 30.0 };
  double                          m_DetectorBlurSigmaMM{ 0.4 };
  unsigned int                    m_Supersampling{ 2 };
  double                          m_StepFraction{ 0.8 };
  unsigned int                    m_Seed{ 1 };
  unsigned int                    m_NumberOfWorkUnits{ 0 };
  bool                            m_ThrowIfViewMissesVolume{ true };
  double                          m_FractionOfRaysHittingVolume{ 0.0 };
  OutputImageType::Pointer        m_Output;
  OutputImageType::Pointer        m_Primary;
};

} // namespace itk

#endif
