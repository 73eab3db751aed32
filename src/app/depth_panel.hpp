// The dock panel with the depth-from-luminance parameters. Every edit emits settingsChanged at
// once (slider drags included), so the window can recompute the depth live.
#pragma once

#include <vector>

#include <QWidget>

#include "pelt/depth.hpp"

class QCheckBox;
class QComboBox;
class QDoubleSpinBox;
class QGridLayout;
class QSlider;

namespace pelt::app {

class DepthPanel : public QWidget {
    Q_OBJECT
public:
    explicit DepthPanel(QWidget* parent = nullptr);

    // The panel's values over the defaults for everything it does not show.
    pelt::DepthSettings settings() const;
    // Shows `s`; emits settingsChanged once if anything changed.
    void setSettings(const pelt::DepthSettings& s);

signals:
    void settingsChanged();

private:
    // A slider and a spin box showing one value. The spin box holds the value; the slider holds
    // value * factor as an integer, or on a log scale, where equal moves multiply the value
    // alike (for the sigmas, whose useful values span two decades).
    struct Param {
        QSlider* slider = nullptr;
        QDoubleSpinBox* spin = nullptr;
        double factor = 1.0;
        bool log = false;
        double min = 0, max = 1;
        int toSlider(double value) const;
        double fromSlider(int position) const;
    };
    enum class Scale { Linear, Log };
    Param addParam(QGridLayout* grid, const QString& name, const QString& label, const QString& tip,
                   double min, double max, int decimals, const QString& suffix, Scale scale);
    static void showValue(const Param& p, double value);

    Param spatial_, intensity_, multiplier_, reshape_;
    QCheckBox* highlights_ = nullptr;
    QComboBox* highlightMethod_ = nullptr;
    pelt::DepthSettings base_;  // the settings last given: the fields the panel has no control for come from it
    bool quiet_ = false;  // set while setSettings fills the widgets, so it can emit only once
};

}  // namespace pelt::app
